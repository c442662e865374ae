"""Push-spec perception settings: novel-region proposals need a solid core (`propose_solid_px`), so the goal zone's
anti-aliased rim is never a distractor; the kitchen's defaults keep proposing thin pieces."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.verifier.config import DistractorConfig, configs_from_spec
from services.verifier.persistence import novelty_pixels, propose_regions, solid
from shared.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]


def _frame():
    frame = np.empty((96, 96, 3), np.uint8)
    frame[:] = (206, 202, 192)                       # the push table
    frame[40, 20:50] = (181, 204, 171)               # a 1-px rim: half table, half goal zone
    frame[60:68, 60:68] = (120, 60, 170)             # a purple box the segmentation missed
    return frame


def test_solid_keeps_blobs_and_drops_lines():
    line = np.zeros((20, 20), bool)
    line[5, 2:18] = True
    line[5:18, 2] = True                             # an L of two 1-px lines (the zone's corner)
    blob = np.zeros((20, 20), bool)
    blob[5:8, 5:8] = True
    assert not solid(line, 1) and solid(blob, 1)


def test_the_push_spec_proposes_the_box_but_not_the_zone_rim():
    frame, id_map = _frame(), np.zeros((96, 96), np.int32)
    novel = novelty_pixels(np.full((12, 12), 2.0, np.float32), id_map.shape)
    kitchen = propose_regions(frame, id_map, novel, DistractorConfig())
    push_cfg, _ = configs_from_spec(load_spec(ROOT / "specs/push.yaml"))
    assert push_cfg.propose_solid_px == 1 and DistractorConfig().propose_solid_px == 0
    push = propose_regions(frame, id_map, novel, push_cfg)
    assert len(kitchen) == 2 and any(r[40, 20:50].all() for r in kitchen)
    assert len(push) == 1 and push[0][60:68, 60:68].all() and not push[0][40].any()
