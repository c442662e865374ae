"""A 2-trial `reoi bench --in-process` run on the shipped checkpoints (skipped without them)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from shared.settings import Settings

settings = Settings()
missing = [p for p in (settings.world_model_checkpoint / "config.json", settings.depth_checkpoint / "model.safetensors")
           if not p.exists()]
has_region = (settings.world_model_checkpoint / "trust_region.safetensors").exists()
pytestmark = pytest.mark.skipif(bool(missing), reason=f"no trained checkpoint: {', '.join(map(str, missing))} absent")


def test_two_trials_in_process(tmp_path):
    from reoi.cli import app

    out = tmp_path / "bench.json"
    result = CliRunner().invoke(app, ["bench", "--trials", "2", "--in-process", "--plans", "4", "--json", str(out),
                                      "--report", str(tmp_path), "--no-progress"])
    assert result.exit_code == 0, result.output
    s = json.loads(out.read_text())
    assert s["trials"] == 2
    assert set(s["planning"]) == {"direct", "reoi", "oracle"} | ({"trust_region"} if has_region else set())
    for m in ("direct", "reoi"):
        assert {"ssim_full", "ssim_id", "psnr_full"} <= set(s["prediction_quality"][m])
    assert 0 <= s["verifier"]["verification_accuracy"] <= 1 and 0 <= s["verifier"]["selection_accuracy"] <= 1
    kinds = s["planning_by_trial_kind"]
    assert kinds["distractor_in_the_way"]["trials"] + kinds["no_distractor_in_the_way"]["trials"] == 2
    assert (tmp_path / "report.html").read_text().startswith("<!doctype html>")
