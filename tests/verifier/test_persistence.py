"""Persistence-based distractor identification on hand-made frames."""

from __future__ import annotations

import cv2
import numpy as np

from services.verifier.config import DistractorConfig
from services.verifier.persistence import identify_distractors
from shared.contracts import Instance

TABLE = (214, 212, 204)
BOX, SPOON, ROBOT = 7, 6, 1


def _instance(iid: int, label: str, name: str, id_map: np.ndarray) -> Instance:
    ys, xs = np.nonzero(id_map == iid)
    return Instance(id=iid, label=label, name=name, score=1.0,
                    bbox=[int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1], area=int(xs.size))


def scene():
    """frame0 with a textured box, a spoon and the robot; id_map; instances."""
    rng = np.random.default_rng(0)
    frame0 = np.empty((64, 64, 3), np.uint8)
    frame0[:] = TABLE
    id_map = np.zeros((64, 64), np.int32)
    frame0[20:34, 24:40] = (192, 152, 98)
    frame0[20:34:3, 24:40] = (150, 110, 70)  # tape stripes
    id_map[20:34, 24:40] = BOX
    frame0[44:47, 8:28] = (150, 160, 182)
    id_map[44:47, 8:28] = SPOON
    frame0[2:14, 40:50] = (236, 122, 30)
    id_map[2:14, 40:50] = ROBOT
    frame0 = np.clip(frame0 + rng.normal(0, 2, frame0.shape), 0, 255).astype(np.uint8)
    instances = [_instance(ROBOT, "robot", "robot", id_map), _instance(BOX, "object", "object", id_map),
                 _instance(SPOON, "object", "spoon", id_map)]
    return frame0, id_map, instances


def run(frame_k: np.ndarray, frame0: np.ndarray, id_map: np.ndarray, instances: list[Instance]):
    return {s.id: s for s in identify_distractors(frame0, frame_k, id_map, instances, DistractorConfig(), k=5)}


def test_a_vanished_patch_is_flagged_and_a_persisting_one_is_not():
    frame0, id_map, instances = scene()
    frame_k = cv2.GaussianBlur(frame0, (3, 3), 0.6)  # the world model blurs everything a little
    frame_k[20:34, 24:40] = TABLE  # the box melted into the table
    frame_k[2:14, 40:50] = TABLE  # the robot moved away: never a candidate
    scores = run(frame_k, frame0, id_map, instances)
    assert set(scores) == {BOX, SPOON}
    assert scores[BOX].flagged and scores[BOX].score > 0.8
    assert "degraded by frame 5" in scores[BOX].reason
    assert not scores[SPOON].flagged and scores[SPOON].score < DistractorConfig().threshold


def test_a_smeared_patch_is_flagged_even_if_not_table_coloured():
    frame0, id_map, instances = scene()
    frame_k = frame0.copy()
    frame_k[20:34, 24:40] = (120, 120, 150)  # warped into something else
    scores = run(frame_k, frame0, id_map, instances)
    assert scores[BOX].flagged and not scores[SPOON].flagged


def test_an_unchanged_scene_flags_nothing():
    frame0, id_map, instances = scene()
    scores = run(frame0.copy(), frame0, id_map, instances)
    assert not any(s.flagged for s in scores.values())
    assert all(s.score < 0.05 for s in scores.values())


def test_tiny_regions_are_reported_but_never_flagged():
    frame0, id_map, instances = scene()
    id_map[60, 60] = 9
    tiny = Instance(id=9, label="object", name="object", score=1.0, bbox=[60, 60, 61, 61], area=1)
    frame_k = frame0.copy()
    frame_k[60, 60] = (0, 0, 0)
    scores = run(frame_k, frame0, id_map, instances + [tiny])
    assert not scores[9].flagged and "too small" in scores[9].reason
