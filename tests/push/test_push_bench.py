"""`reoi bench --spec push` drives the push simulator (sim/embodiments.py); the kitchen stays the default."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[2]
PUSH_WM = ROOT / "checkpoints/push/world_model/config.json"


@pytest.fixture
def spec_env(monkeypatch):
    """REOI_SPEC as the test leaves it is put back, with the settings cache (apply_spec exports the spec)."""
    from shared.settings import get_settings

    monkeypatch.setenv("REOI_SPEC", "kitchen")
    get_settings.cache_clear()
    yield monkeypatch
    monkeypatch.undo()
    get_settings.cache_clear()


def test_embodiments_map_specs_to_simulators(spec_env):
    from sim.embodiments import current, embodiment

    assert embodiment("kitchen").name == "kitchen" and embodiment("some-kitchen-copy").name == "kitchen"
    assert current().name == "kitchen"
    push = embodiment("push")
    assert push.distractors == ROOT / "sim/push/distractors/default.json"
    from sim.distractor_spec import load_distractors

    trial = push.make_trial(0, 11, load_distractors(push.distractors), 4, 8)
    assert trial.plans.shape == (4, 8, 2) and trial.observation.shape == (96, 96, 3) and len(trial.proprio) == 2
    assert trial.true_rgb.shape == (4, 8, 96, 96, 3) and trial.distractor_ids()
    assert trial.target_centroid(trial.observation) is not None
    spec_env.setenv("REOI_SPEC", "push")
    from shared.settings import get_settings

    get_settings.cache_clear()
    assert current().name == "push"


def test_the_demo_scene_follows_the_spec(spec_env):
    from reoi.demo import make_scene
    from shared.settings import get_settings

    spec_env.setenv("REOI_SPEC", "push")
    get_settings.cache_clear()
    scene = make_scene(plans=3, steps=4)
    assert scene.plans.shape == (3, 4, 2) and scene.observation.shape == (96, 96, 3)
    body = scene.select_body()
    assert np.asarray(body["plans"]).shape == (3, 4, 2) and len(body["proprio"]) == 2


@pytest.mark.slow
@pytest.mark.skipif(not PUSH_WM.exists(), reason="no push world-model checkpoint shipped")
def test_one_push_trial_in_process(spec_env, tmp_path):
    from reoi.cli import app

    out = tmp_path / "bench.json"
    result = CliRunner().invoke(app, ["bench", "--spec", "push", "--trials", "1", "--plans", "4", "--in-process",
                                      "--json", str(out), "--report", str(tmp_path), "--no-progress"])
    assert result.exit_code == 0, result.output
    s = json.loads(out.read_text())
    assert s["trials"] == 1 and s["distractors_file"].endswith("sim/push/distractors/default.json")
    assert set(s["planning"]) == {"direct", "reoi", "oracle"}    # push ships no trust region: left out
    assert s["trust_region_mode"].startswith("left out: no trust region")
    assert len(s["prediction_quality"]["reoi"]["ssim_full_by_step"]) == 8
    assert np.asarray(s["rows"][0]["methods"]["oracle"]["statuses"]).shape == (4,)
