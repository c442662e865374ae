import json

import numpy as np
from safetensors.numpy import load_file

from services.world_model.model.checkpoint import load_checkpoint
from services.world_model.train import LOG_FILE, train
from services.world_model.train_config import RunConfig
from services.world_model.train_data import WindowSampler, load_episodes
from tests.world_model.conftest import TINY_MODEL


def _rc(epochs, **train):
    base = {"epochs": epochs, "minutes": None, "batch_size": 4, "steps_per_epoch": 4, "rollout_steps": 2,
            "reconstruct_every_x_batch": 4, "num_reconstruct_samples": 2, "val_episodes": 2, "val_steps": 3,
            "threads": 1, "warmup_steps": 1}
    return RunConfig.from_dict({"model": dict(TINY_MODEL), "train": {**base, **train}})


def test_sampler_padding_and_hold_actions(tiny_data):
    eps = load_episodes(tiny_data[0])
    s = WindowSampler(eps, num_hist=3, rollout_steps=2, p_pad=1.0, p_infer=0.0)
    b = s.sample(16, np.random.default_rng(0))
    assert b["obs"].shape == (16, 5, 64, 64, 3) and b["actions"].shape == (16, 4, 4)
    assert np.array_equal(b["obs"][:, 0], b["obs"][:, 1])  # padded windows start with a repeated frame 0
    assert np.allclose(b["actions"][:, 0], b["proprio"][:, 0])  # ... whose action is "hold"


def test_training_smoke_loss_decreases(tiny_data, tmp_path):
    train_dir, val_dir = tiny_data
    rec = train(train_dir, tmp_path / "run", _rc(6, encoder_lr=3e-3, decoder_lr=3e-3, predictor_lr=3e-3),
                val=val_dir, log=lambda s: None)
    lines = [json.loads(x) for x in (tmp_path / "run" / LOG_FILE).read_text().splitlines()]
    assert len(lines) == 6 and rec["epoch"] == 6
    assert lines[-1]["loss"] < lines[0]["loss"]
    assert len(lines[-1]["val_ssim_by_step"]) == 3
    assert list((tmp_path / "run" / "samples").glob("*.png"))
    load_checkpoint(tmp_path / "run" / "checkpoint")  # the run folder's export loads


def test_resume_matches_uninterrupted(tiny_data, tmp_path):
    train_dir = tiny_data[0]
    flat = {"min_lr_ratio": 1.0}  # the cosine schedule depends on the budget; keep it flat so 1+1 epochs == 2
    train(train_dir, tmp_path / "a", _rc(2, **flat), log=lambda s: None)
    train(train_dir, tmp_path / "b", _rc(1, **flat), log=lambda s: None)
    train(train_dir, tmp_path / "b", _rc(2, **flat), resume=True, log=lambda s: None)
    a = load_file(str(tmp_path / "a" / "state" / "model.safetensors"))
    b = load_file(str(tmp_path / "b" / "state" / "model.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert json.loads((tmp_path / "b" / "state" / "state.json").read_text())["progress"]["step"] == 8


def test_cli_trains_and_exports(tiny_data, tmp_path):
    from typer.testing import CliRunner

    from reoi.cli import app

    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps(_rc(1, ae_fraction=0.5, reconstruct_every_x_batch=0).to_dict()))
    args = ["train", "world-model", "--data", str(tiny_data[0]), "--out", str(tmp_path / "run"), "--config", str(cfg),
            "--val", str(tmp_path / "absent"), "--epochs", "1", "--threads", "1", "--export", str(tmp_path / "export")]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert (tmp_path / "export" / "model.safetensors").exists() and (tmp_path / "run" / "log.jsonl").exists()
    load_checkpoint(tmp_path / "export")
