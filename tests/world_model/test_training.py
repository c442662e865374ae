import json

import numpy as np
from safetensors.numpy import load_file

from services.world_model.model.checkpoint import load_checkpoint
from services.world_model.train import LOG_FILE, train
from services.world_model.train_config import RunConfig
from services.world_model.train_data import Episodes, WindowSampler, frame_change, gripper_events, load_episodes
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


def _static_episodes(n: int, steps: int) -> Episodes:
    return Episodes(obs=np.zeros((n, steps + 1, 64, 64, 3), np.uint8), actions=np.zeros((n, steps, 4), np.float32),
                    proprio=np.zeros((n, steps + 1, 4), np.float32), kind=np.zeros(n, np.int8),
                    scene_seed=np.arange(n, dtype=np.int64))


def test_frame_change_is_the_share_of_changed_pixels():
    eps = _static_episodes(2, 4)
    eps.obs[1, 3:, :16] = 200  # a quarter of the frame changes between frames 2 and 3
    eps.obs[1, 4:, :, :, 0] = 210  # a tiny change (10 < threshold) between 3 and 4 ...
    change = frame_change(eps.obs)
    assert change.shape == (2, 4)
    assert change[1, 2] == 0.25 and change[0].sum() == 0
    assert np.isclose(change[1, 3], 0.75)  # ... except where the red channel jumped from 0


def test_motion_sampling_draws_the_windows_whose_predicted_frames_change():
    eps = _static_episodes(6, 10)
    eps.obs[4, 7:, 20:30, 20:30] = 255  # only episode 4 moves, between frames 6 and 7
    s = WindowSampler(eps, num_hist=3, rollout_steps=2, p_pad=0.0, p_infer=0.0, p_motion=1.0)
    rng = np.random.default_rng(0)
    picks = [s.indices(rng) for _ in range(200)]
    assert {ep for ep, _ in picks} == {4}
    # the window's trained transitions are frames start+2 -> start+3 and start+3 -> start+4; one of them is 6 -> 7
    assert {int(idx[0]) for _, idx in picks} == {3, 4}
    uniform = WindowSampler(eps, num_hist=3, rollout_steps=2, p_pad=0.0, p_infer=0.0)
    assert len({ep for ep, _ in (uniform.indices(rng) for _ in range(200))}) == 6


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


def test_fine_tune_starts_from_the_checkpoint_without_an_autoencoder_phase(tiny_data, tmp_path):
    train_dir = tiny_data[0]
    train(train_dir, tmp_path / "base", _rc(1, ae_fraction=0.5), log=lambda s: None)
    base = tmp_path / "base" / "checkpoint"
    still = {"encoder_lr": 0.0, "decoder_lr": 0.0, "predictor_lr": 0.0, "action_encoder_lr": 0.0, "init_from": str(base),
             "ae_fraction": 0.5}
    rc = _rc(1, **still)
    rc.model.latent_dim += 8  # ignored: a fine-tune keeps the checkpoint's model config
    train(train_dir, tmp_path / "tuned", rc, log=lambda s: None)
    a, b = load_file(str(base / "model.safetensors")), load_file(str(tmp_path / "tuned" / "checkpoint" / "model.safetensors"))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)  # zero learning rate: unchanged
    record = json.loads((tmp_path / "tuned" / LOG_FILE).read_text().splitlines()[0])
    assert "latent" in record  # world-model steps from the first step, no reconstruction-only warm-up
    saved = json.loads((tmp_path / "tuned" / "run_config.json").read_text())
    assert saved["train"]["init_from"] == str(base) and saved["model"] == json.loads((base / "config.json").read_text())


def test_cli_rejects_an_init_from_that_is_not_a_checkpoint(tiny_data, tmp_path):
    from typer.testing import CliRunner

    from reoi.cli import app

    result = CliRunner().invoke(app, ["train", "world-model", "--data", str(tiny_data[0]), "--out", str(tmp_path / "r"),
                                      "--init-from", str(tmp_path), "--epochs", "1"])
    assert result.exit_code == 2 and "--init-from" in result.output


def test_load_grown_keeps_old_weights_and_zeroes_new_inputs():
    import pytest
    import torch

    from services.world_model.train import load_grown

    old, new = torch.nn.Linear(3, 2), torch.nn.Linear(4, 2)
    assert load_grown(new, old.state_dict()) == ["weight"]
    x = torch.randn(5, 3)
    assert torch.allclose(new(torch.cat([x, torch.randn(5, 1)], -1)), old(x))  # the new input is ignored at first
    with pytest.raises(ValueError, match="cannot initialise"):
        load_grown(torch.nn.Linear(3, 5), old.state_dict())  # outputs may not grow
    with pytest.raises(ValueError, match="missing"):
        load_grown(torch.nn.Linear(3, 2, bias=False).requires_grad_(False), {})


def test_shipped_training_configs_load():
    from pathlib import Path

    folder = Path(__file__).parents[2] / "services" / "world_model"
    configs = [folder / "train_default.json", *sorted((folder / "finetune").glob("*.json"))]
    assert len(configs) >= 3
    for path in configs:
        RunConfig.load(path)  # validated: unknown keys or bad values raise


def test_gripper_events_are_low_grasp_attempts_and_releases():
    actions = np.array([[[0, 0, 0.05, 1], [0, 0, 0.3, 1], [0, 0, 0.3, 0], [0, 0, 0.3, 1], [0, 0, 0.3, 0]]], np.float32)
    proprio = np.zeros((1, 6, 4), np.float32)
    proprio[0, 1:, 3] = [1, 1, 0, 1, 0]   # closed after each action as commanded
    # close low (attempt), stay closed, open (release), close high (grasps nothing: no event), open (release)
    assert gripper_events(actions, proprio).tolist() == [[True, False, True, False, True]]


def test_event_sampling_draws_windows_with_a_grasp_attempt():
    eps = _static_episodes(5, 10)
    eps.actions[2, 6, 3] = 1.0           # episode 2 closes the gripper at table height at transition 6
    s = WindowSampler(eps, num_hist=3, rollout_steps=2, p_pad=0.0, p_infer=0.0, p_event=1.0)
    picks = [s.indices(np.random.default_rng(i)) for i in range(100)]
    assert {ep for ep, _ in picks} == {2} and {int(idx[0]) for _, idx in picks} == {3, 4}


def test_motion_loss_with_predicted_motion_sees_a_hallucinated_change():
    import torch

    from services.world_model.model.losses import motion_loss

    previous = torch.zeros(1, 3, 16, 16) - 1
    target = previous.clone()
    target[..., :2, :2] = 1.0            # the truth changes 4 pixels
    pred = target.clone()
    pred[..., 8:12, 8:12] = 1.0           # the prediction also invents a 16-pixel blob
    plain = motion_loss(pred, target, previous)
    assert float(plain) == 0.0            # outside the truth's change: unseen
    assert float(motion_loss(pred, target, previous, with_predicted=True)) > 0.5


def test_target_loss_weighs_a_missing_and_an_invented_pepper():
    import torch

    from services.world_model.model.losses import dominant_colour_mask, target_loss

    table = torch.full((1, 3, 16, 16), 0.6)
    truth = table.clone()
    truth[:, :, 2:4, 2:4] = torch.tensor([-0.7, 0.3, -0.6])[:, None, None]  # a green pepper (40, 168, 52)
    assert dominant_colour_mask(truth, 1, 0.15).sum() == 4 and dominant_colour_mask(table, 1, 0.15).sum() == 0
    missing = table.clone()                                                  # drawn nowhere
    invented = truth.clone()
    invented[:, :, 10:12, 10:12] = truth[:, :, 2:4, 2:4]                     # and drawn where it is not
    assert float(target_loss(truth, truth)) == 0.0
    for wrong in (missing, invented):   # a plain MSE hardly sees 4 of 256 pixels; this term does
        assert float(target_loss(wrong, truth)) > 5 * float(torch.nn.functional.mse_loss(wrong, truth)) > 0
