"""Training without --out writes a new out/train/<name>-<timestamp>/ and leaves checkpoints/ untouched."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import subprocess

import pytest
from typer.testing import CliRunner

import shared.checkpoints
from shared.checkpoints import default_train_dir
from shared.settings import REPO_ROOT

CHECKPOINTS = REPO_ROOT / "checkpoints"


def _checkpoints_state() -> tuple[dict, str | None]:
    """(sha256 of every file under checkpoints/, `git status --porcelain -- checkpoints` or None without git)."""
    digests = {str(p.relative_to(REPO_ROOT)): hashlib.sha256(p.read_bytes()).hexdigest()
               for p in sorted(CHECKPOINTS.rglob("*")) if p.is_file()}
    git = shutil.which("git")
    status = None
    if git and (REPO_ROOT / ".git").exists():
        status = subprocess.run([git, "status", "--porcelain", "--", "checkpoints"], cwd=REPO_ROOT,
                                capture_output=True, text=True, check=True).stdout
    return digests, status


@pytest.fixture
def train_root(tmp_path, monkeypatch):
    """The default run root redirected to tmp_path; checkpoints/ is compared before and after the test."""
    monkeypatch.setattr(shared.checkpoints, "TRAIN_ROOT", tmp_path / "train")
    before = _checkpoints_state()
    yield tmp_path / "train"
    after = _checkpoints_state()
    assert after[0] == before[0], "training changed files under checkpoints/"
    assert after[1] == before[1], f"git status of checkpoints/ changed: {after[1]!r}"


def _invoke(args: list[str]):
    from reoi.cli import app

    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    return result


def _only_run(root, name: str):
    runs = sorted(root.glob(f"{name}-*"))
    assert len(runs) == 1, runs
    return runs[0]


def test_default_train_dir_is_new_and_timestamped(tmp_path):
    first = default_train_dir("depth", tmp_path)
    assert first.parent == tmp_path and first.name.startswith("depth-") and len(first.name) == len("depth-20260101-000000")
    first.mkdir()
    second = default_train_dir("depth", tmp_path)
    assert second != first and not second.exists()


@pytest.mark.slow
def test_depth_training_without_out(train_root, monkeypatch):
    import services.depth.train as depth_train
    from services.depth.model.config import DepthNetConfig

    real = depth_train.train_depth

    def tiny(out, cfg, progress=True):  # a small network and one validation scene: seconds, not minutes
        return real(out, dataclasses.replace(cfg, val_scenes=1, net=DepthNetConfig(widths=(4, 8, 8))), progress)

    monkeypatch.setattr(depth_train, "train_depth", tiny)
    _invoke(["train", "depth", "--steps", "1", "--scenes", "1", "--poses", "2", "--batch-size", "2", "--threads", "1",
             "--no-progress"])
    assert (_only_run(train_root, "depth") / "model.safetensors").is_file()


@pytest.mark.slow
def test_world_model_training_without_out(train_root, tmp_path):
    from tests.world_model.conftest import TINY_MODEL
    from tests.world_model.synthetic import write_dataset

    data = write_dataset(tmp_path / "data", n=4, horizon=8, seed=0)
    train = {"epochs": 1, "minutes": None, "batch_size": 4, "steps_per_epoch": 2, "rollout_steps": 2, "ae_fraction": 0.5,
             "reconstruct_every_x_batch": 0, "num_reconstruct_samples": 2, "val_episodes": 2, "val_steps": 3,
             "threads": 1, "warmup_steps": 1}
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"model": dict(TINY_MODEL), "train": train}))
    _invoke(["train", "world-model", "--data", str(data), "--config", str(cfg), "--val", str(tmp_path / "absent")])
    assert (_only_run(train_root, "world-model") / "checkpoint" / "model.safetensors").is_file()


@pytest.mark.slow
@pytest.mark.skipif(not (CHECKPOINTS / "world_model" / "model.safetensors").is_file(), reason="no shipped world model")
def test_trust_region_without_out(train_root, tmp_path):
    from sim.dataset import write_dataset

    data = tmp_path / "data"
    write_dataset(data, 4, 0, steps=8, seed=0, shard_size=4)
    _invoke(["train", "trust-region", "--data", str(data), "--horizon", "4", "--windows", "2", "--check-scenes", "0",
             "--threads", "1", "--no-progress"])
    run = _only_run(train_root, "trust-region")
    assert {"trust_region.safetensors", "trust_region.json", "model.safetensors", "config.json"} <= {
        p.name for p in run.iterdir()}


def test_resume_without_out_is_refused():
    from reoi.cli import app

    result = CliRunner().invoke(app, ["train", "world-model", "--resume"])
    assert result.exit_code == 2 and "--out" in result.output
