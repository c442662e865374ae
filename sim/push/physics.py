"""Quasi-static 2-D pushing: the pusher moves in a straight line toward its waypoint (at most MAX_STEP_M),
in sub-steps of SUBSTEP_M; where its disk penetrates the block, the block is pushed out along the contact
normal and turned by the push's moment about its centre. Nothing pushes a distractor: a distractor the
pusher or the block comes within `margin` of is a collision (the rollout records it and goes on).
"""

from __future__ import annotations

import cv2
import numpy as np

from sim.push import scene as S
from sim.push.render import footprint

SUBSTEP_M = 0.004
TURN_GAIN = 0.25          # how strongly an off-centre push turns the block
GRID_M = 0.002            # resolution of the distractor clearance map
_GRID = int(round(2 * S.TABLE_HALF / GRID_M))


def clearance_maps(scene: S.PushScene) -> list[np.ndarray]:
    """Per distractor, _GRID,_GRID float32: metres from each cell to it (0 inside it)."""
    maps = []
    for d in scene.distractors:
        occ = np.zeros((_GRID, _GRID), np.uint8)
        outline = footprint(d)
        pts = np.stack([(outline[:, 0] + S.TABLE_HALF) / GRID_M, (S.TABLE_HALF - outline[:, 1]) / GRID_M], -1)
        cv2.fillPoly(occ, [np.round(pts * 16).astype(np.int32)], 1, shift=4)
        maps.append(cv2.distanceTransform((occ == 0).astype(np.uint8), cv2.DIST_L2, 5) * GRID_M)
    return maps


def _lookup(cmap: np.ndarray, xy: np.ndarray) -> np.ndarray:
    col = np.clip(((xy[..., 0] + S.TABLE_HALF) / GRID_M).astype(int), 0, _GRID - 1)
    row = np.clip(((S.TABLE_HALF - xy[..., 1]) / GRID_M).astype(int), 0, _GRID - 1)
    return cmap[row, col]


def _block_outline(block: tuple[float, float, float], per_side: int = 12) -> np.ndarray:
    corners = S.block_corners(block)
    t = np.linspace(0, 1, per_side, endpoint=False)[:, None]
    return np.concatenate([corners[i] + t * (corners[(i + 1) % 4] - corners[i]) for i in range(4)])


def touches(cmap: np.ndarray, pusher: np.ndarray, block: tuple[float, float, float], margin: float = 0.0) -> bool:
    """Whether the pusher disk or the block comes within `margin` metres of the distractor of `cmap`."""
    if _lookup(cmap, pusher) <= S.PUSHER_RADIUS + margin:
        return True
    return bool((_lookup(cmap, _block_outline(block)) <= margin + GRID_M * 0.5).any())


def resolve(pusher: np.ndarray, block: tuple[float, float, float], motion: np.ndarray | None = None) -> tuple[float, float, float]:
    """Moves the block out of the pusher's disk (if it penetrates) -> the new block pose. A push whose
    contact normal faces the pusher's `motion` (unit vector; within 60 degrees) carries the block along
    the motion (friction at the contact), so a push near the middle of a side goes straight."""
    x, y, yaw = block
    c, s = np.cos(yaw), np.sin(yaw)
    rel = pusher - (x, y)
    q = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])   # pusher centre, block frame
    h = S.BLOCK_HALF
    closest = np.clip(q, -h, h)
    inside = np.all(np.abs(q) < h)
    if inside:  # centre inside the block: out through the nearest side
        axis = int(np.argmax(np.abs(q)))
        closest = q.copy()
        closest[axis] = np.sign(q[axis]) * h
        normal = np.zeros(2)
        normal[axis] = np.sign(q[axis]) or 1.0
        pen = S.PUSHER_RADIUS + abs(h - abs(q[axis]))
    else:
        delta = q - closest
        dist = float(np.hypot(*delta))
        if dist >= S.PUSHER_RADIUS:
            return block
        normal = delta / max(dist, 1e-9)
        pen = S.PUSHER_RADIUS - dist
    move_local = -normal * pen
    turn = TURN_GAIN * (closest[0] * move_local[1] - closest[1] * move_local[0]) / (h * h)
    move = np.array([c * move_local[0] - s * move_local[1], s * move_local[0] + c * move_local[1]])
    if motion is not None:
        cos = float(np.dot(move, motion)) / max(pen, 1e-12)   # cos(angle between the push-out and the motion)
        if cos > 0.5:
            move = motion * pen / max(cos, 0.7)
    nx, ny = np.clip(np.array([x, y]) + move, -S.TABLE_HALF + h, S.TABLE_HALF - h)
    return float(nx), float(ny), float(yaw + turn)


def cap(start: np.ndarray, waypoint: np.ndarray) -> np.ndarray:
    """The point the pusher reaches this step: toward `waypoint`, at most MAX_STEP_M, on the table."""
    target = np.clip(np.asarray(waypoint, dtype=np.float64), -S.REACH, S.REACH)
    delta = target - start
    dist = float(np.hypot(*delta))
    if dist > S.MAX_STEP_M:
        target = start + delta * (S.MAX_STEP_M / dist)
    return target


def step(scene: S.PushScene, waypoint: np.ndarray, cmaps: list[np.ndarray], margin: float = 0.0) -> set[int]:
    """Moves scene's pusher (and block) one action in place -> indices of the distractors touched."""
    start = np.asarray(scene.pusher, dtype=np.float64)
    end = cap(start, waypoint)
    n = max(1, int(np.ceil(np.hypot(*(end - start)) / SUBSTEP_M)))
    hit: set[int] = set()
    block = scene.block
    direction = (end - start) / max(float(np.hypot(*(end - start))), 1e-12)
    for j in range(1, n + 1):
        p = start + (end - start) * (j / n)
        block = resolve(p, block, direction)
        block = resolve(p, block, direction)
        hit |= {i for i, cmap in enumerate(cmaps) if i not in hit and touches(cmap, p, block, margin)}
    scene.pusher, scene.block = (float(end[0]), float(end[1])), block
    return hit
