"""Benchmark trials: which plans run into a novel distractor (the simulator's own record)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.bench.trials import make_trial
from sim.distractor_spec import load_distractors

DEFAULT = Path(__file__).resolve().parents[2] / "sim" / "distractors" / "default.json"


def test_hits_distractor_names_the_plans_that_run_into_a_distractor():
    trial = make_trial(0, 1202413557, load_distractors(DEFAULT), plans=8, horizon=8)  # two boxes and a pot
    assert [d.name for d in trial.sim.scene.distractors] == ["cardboard_box", "cardboard_box", "pressure_pot"]
    hits = trial.hits_distractor
    assert np.flatnonzero(hits).tolist() == [3, 6]
    assert all(trial.label(k) == "collision" for k in np.flatnonzero(hits))
