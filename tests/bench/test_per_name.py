"""The bench's per-distractor-name detection figures and the stage that lost each collision ReOI executed."""

from __future__ import annotations

import dataclasses

import numpy as np

from sim.bench import metrics as M
from sim.bench.per_name import detection_by_name, lost_collision, markdown_rows, summarize_by_name
from sim.bench.trials import make_trial
from sim.distractor_spec import DEFAULT_FILE, load_distractors


def _trial():
    specs = load_distractors(DEFAULT_FILE)
    for seed in range(20):
        trial = make_trial(0, seed, specs, plans=2, horizon=3)
        if len(trial.distractor_ids()) >= 2:
            return trial
    raise AssertionError("no scene with two distractors")


def test_per_name_counts_true_near_and_elsewhere_detections():
    trial = _trial()
    first, second = trial.distractor_ids()[:2]
    names = {i.id: i.name for i in trial.sim.instance_table}
    box = M.mask_bbox(trial.obs_instances == first)
    near = M.mask_bbox(trial.obs_instances == second)
    sliver = [near[0], near[1], near[0] + 1, near[1] + 1]          # overlaps the second, IoU < 0.3
    got = detection_by_name(trial, [box, sliver, [0, 0, 1, 1]])
    per = got["per_name"]
    assert per[names[first]]["tp"] >= 1 and got["matched_names"][0] == names[first]
    assert per[names[second]]["false_near"] >= 1 and got["false_elsewhere"] == 1
    diag = {"by_name": got, "lost_collision": None}
    summary = summarize_by_name([diag, diag])
    row = summary["detection_by_name"][names[first]]
    assert row["tp"] == 2 * per[names[first]]["tp"] and 0 < row["recall"] <= 1
    assert summary["missed_collisions"]["count"] == 0
    assert any(names[first] in line for line in markdown_rows({"diagnostics": summary}))


def test_a_collision_with_an_unidentified_distractor_is_lost_at_the_distractor_stage():
    trial = _trial()
    name = trial.sim.scene.distractors[0].name
    crash = dataclasses.replace(trial.records[0], collision=True, collided_with=[name])
    trial.records[0] = crash
    assert lost_collision(trial, 0, matched_names=[])["stage"] == "distractors"
    assert lost_collision(trial, 0, matched_names=[name])["stage"] == "verify"
    assert lost_collision(trial, None, matched_names=[]) is None
    trial.records[1] = dataclasses.replace(trial.records[1], collision=False)
    assert lost_collision(trial, 1, matched_names=[]) is None
    assert np.asarray(trial.good).shape == (2,)


def test_a_collision_with_one_of_two_same_named_distractors_is_lost_at_the_distractor_stage_if_one_was_missed():
    specs = load_distractors(DEFAULT_FILE)[:1]               # one spec: every distractor of the scene has its name
    for seed in range(40):
        trial = make_trial(0, seed, specs, plans=2, horizon=3)
        if len(trial.distractor_ids()) >= 2:
            break
    else:
        raise AssertionError("no scene with two distractors of one name")
    name = specs[0].name
    trial.records[0] = dataclasses.replace(trial.records[0], collision=True, collided_with=[name])
    assert lost_collision(trial, 0, matched_names=[name])["stage"] == "distractors"
    assert lost_collision(trial, 0, matched_names=[name] * len(trial.distractor_ids()))["stage"] == "verify"
