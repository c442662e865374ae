"""examples/robot_loop.py against the in-process stack (the shipped checkpoints, every stage in this process)."""

from __future__ import annotations

import importlib.util

import pytest

from shared.settings import REPO_ROOT, Settings

settings = Settings()
missing = [p for p in (settings.world_model_checkpoint / "config.json", settings.depth_checkpoint / "model.safetensors")
           if not p.exists()]


def _example():
    spec = importlib.util.spec_from_file_location("robot_loop", REPO_ROOT / "examples" / "robot_loop.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.skipif(bool(missing), reason="no trained checkpoints")
def test_robot_loop_runs_against_the_in_process_stack(monkeypatch, tmp_path):
    monkeypatch.setenv("REOI_RECORD_DIR", str(tmp_path))
    example = _example()
    with example.in_process_client() as client:
        selections = example.run_loop(client, steps=2, k=4, horizon=6)
    assert 1 <= len(selections) <= 2
    for selection in selections:
        assert selection.decision in ("execute", "escalate") and len(selection.plans) == 4 and selection.request_id
    assert all(s.execute for s in selections[:-1])      # the loop stops only at an escalation
