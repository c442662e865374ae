"""Collision tests against entity volumes and the table, and where a dropped object lands."""

from __future__ import annotations

import numpy as np

from shared.constants import TABLE_SIZE
from sim.render import FLOOR_Z
from sim.scene import PEPPER_RADII, Entity

TABLE_NAME = "table"
PEPPER_CONTACT_TOLERANCE = 0.004   # a carried pepper may touch a surface this deep without colliding
_DROP_START_ABOVE = 1e-3


def on_table(xy: np.ndarray) -> np.ndarray:
    """xy: N,2 -> N bool (inside the table-top footprint)."""
    return (np.abs(xy[:, 0]) <= TABLE_SIZE[0] / 2) & (np.abs(xy[:, 1]) <= TABLE_SIZE[1] / 2)


def colliding_names(points: np.ndarray, margins: np.ndarray, entities: list[Entity], skip_ids: set[int]) -> list[str]:
    """points: P,3 world, margins: P -> names of entities (and 'table') any point is inside."""
    hits = []
    for ent in entities:
        if ent.id in skip_ids:
            continue
        if any(prim.contains(points, margins).any() for prim in ent.primitives):
            hits.append(ent.name)
    if np.any(on_table(points[:, :2]) & (points[:, 2] - margins < 0.0)):
        hits.append(TABLE_NAME)
    return hits


def pepper_collision_points(center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pepper's centre and its 6 extreme points -> points: 7,3, margins: 7 (slightly negative)."""
    r = np.asarray(PEPPER_RADII)
    offsets = np.vstack([np.zeros(3), np.diag(r), -np.diag(r)])
    points = np.asarray(center, dtype=np.float64) + offsets
    return points, np.full(len(points), -PEPPER_CONTACT_TOLERANCE)


def support_height(xy: tuple[float, float], below_z: float, entities: list[Entity], skip_ids: set[int]) -> float:
    """Height of the highest surface under (x, y) and below `below_z` (entities, table, floor)."""
    origin = np.array([xy[0], xy[1], below_z + _DROP_START_ABOVE])
    down = np.array([[0.0, 0.0, -1.0]])
    best = FLOOR_Z
    if on_table(origin[None, :2])[0] and below_z >= 0.0:
        best = 0.0
    for ent in entities:
        if ent.id in skip_ids:
            continue
        for prim in ent.primitives:
            t, _, _ = prim.intersect(origin, down)
            if np.isfinite(t[0]):
                best = max(best, float(origin[2] - t[0]))
    return best
