"""services.verifier.contact.contact: its shortcut for masks far apart gives the full computation's Contact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.verifier.config import GeometryConfig
from services.verifier.contact import _contact_near, _far_apart, contact


def same(a, b) -> bool:
    """Contacts equal field by field, nan equal to nan."""
    return all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(vars(a).values(), vars(b).values()))


def blob(shape, rng) -> np.ndarray:
    """A random rectangle-ish mask with a few holes."""
    mask = np.zeros(shape, bool)
    y, x = rng.integers(0, shape[0] - 2), rng.integers(0, shape[1] - 2)
    h, w = rng.integers(1, 14), rng.integers(1, 14)
    mask[y:y + h, x:x + w] = True
    mask &= rng.random(shape) > 0.1
    if not mask.any():
        mask[y, x] = True
    return mask


@pytest.mark.parametrize("touch_px,clearance_px", [(1, 8.0), (0, 8.0), (2, 3.0), (3, 20.0)])
def test_the_shortcut_gives_the_full_computations_contact(touch_px, clearance_px):
    cfg = GeometryConfig(touch_px=touch_px, clearance_px=clearance_px)
    rng = np.random.default_rng(touch_px * 100 + int(clearance_px))
    shortcuts = 0
    for _ in range(600):
        robot, collider = blob((64, 64), rng), blob((64, 64), rng)
        rdepth = rng.uniform(0.5, 1.5, (64, 64)).astype(np.float32)
        cdepth = rng.uniform(0.5, 1.5, (64, 64)).astype(np.float32)
        shortcuts += _far_apart(robot, collider, cfg) is not None
        assert same(contact(robot, rdepth, collider, cdepth, cfg), _contact_near(robot, rdepth, collider, cdepth, cfg))
    assert shortcuts > 200  # most random pairs lie apart: the shortcut is what was tested


def test_full_clearance_at_the_bound_and_the_distance_below_it():
    cfg = GeometryConfig(touch_px=1, clearance_px=8.0)
    robot, collider = np.zeros((64, 64), bool), np.zeros((64, 64), bool)
    depth = np.ones((64, 64), np.float32)
    robot[10, 10] = True
    for gap in range(2, 14):  # the collider `gap` pixels to the right: a straight chamfer run of 0.955 per pixel
        collider[:] = False
        collider[10, 10 + gap] = True
        c = contact(robot, depth, collider, depth, cfg)
        assert same(c, _contact_near(robot, depth, collider, depth, cfg))
        assert c.pixels == 0 and c.clearance == pytest.approx(min(1.0, 0.955 * gap / 8.0), abs=1e-3)
