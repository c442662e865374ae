"""Random scenes: board + pepper on the left, stove + pan on the right, a spoon as clutter, and
optionally 1-3 novel distractors (at least one in the corridor between board and pan).
"""

from __future__ import annotations

import numpy as np

from sim.distractor_spec import DistractorSpec
from sim.scene import PEPPER_RADII, Board, Distractor, Pan, Scene, Spoon, Stove, TaskLayout

BOARD_X, BOARD_Y = (-0.43, -0.27), (-0.13, 0.13)
STOVE_X, STOVE_Y = (0.28, 0.42), (-0.12, 0.12)
PEPPER_ON_BOARD = (0.04, 0.025)               # max |offset| of the pepper from the board centre
CORRIDOR_X = (-0.12, 0.12)                     # where the corridor distractor stands
CORRIDOR_Y_JITTER = 0.07
CORRIDOR_RESERVE = 0.10                        # radius kept free of the spoon at the corridor centre
PLACEABLE = (0.50, 0.31)                       # |x|, |y| limits of object centres on the table
GRIPPER_START = ((-0.15, 0.15), (0.0, 0.2), (0.30, 0.40))
SPOON_RADIUS = 0.11
CLEARANCE = 0.02
MAX_TRIES = 200


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(*lo_hi))


def sample_layout(rng: np.random.Generator) -> TaskLayout:
    board = Board(center=(_u(rng, BOARD_X), _u(rng, BOARD_Y)), yaw=_u(rng, (-0.25, 0.25)))
    off = [_u(rng, (-m, m)) for m in PEPPER_ON_BOARD]
    pepper = (board.center[0] + off[0], board.center[1] + off[1], board.top + PEPPER_RADII[2])
    stove = Stove(center=(_u(rng, STOVE_X), _u(rng, STOVE_Y)))
    pan = Pan(center=stove.center, base_z=stove.height + 0.004, handle_yaw=_u(rng, (0, 2 * np.pi)))
    return TaskLayout(pepper=pepper, board=board, stove=stove, pan=pan)


def _occupied(layout: TaskLayout) -> list[tuple[np.ndarray, float]]:
    """Footprint circles (centre, radius) of the task objects, incl. the pan handle's tip."""
    b, s, p = layout.board, layout.stove, layout.pan
    tip = np.asarray(p.center) + (p.radius + p.handle_length) * np.array([np.cos(p.handle_yaw), np.sin(p.handle_yaw)])
    mid = (np.asarray(p.center) + tip) / 2
    return [(np.asarray(b.center), float(np.hypot(*b.half))), (np.asarray(s.center), float(np.hypot(*s.half))),
            (mid, p.handle_length / 2 + 0.02), (tip, 0.03)]


def _free(xy: np.ndarray, radius: float, circles: list[tuple[np.ndarray, float]]) -> bool:
    inside = np.all(np.abs(xy) + 0.0 <= PLACEABLE)
    return bool(inside and all(np.linalg.norm(xy - c) >= r + radius + CLEARANCE for c, r in circles))


def _place(rng, radius, circles, x_range=(-PLACEABLE[0], PLACEABLE[0]), y_of_x=None) -> np.ndarray | None:
    for _ in range(MAX_TRIES):
        x = _u(rng, x_range)
        y = y_of_x(x) if y_of_x else _u(rng, (-PLACEABLE[1], PLACEABLE[1]))
        xy = np.array([x, y])
        if _free(xy, radius, circles):
            return xy
    return None


def _corridor_line(layout: TaskLayout):
    (x0, y0), (x1, y1) = layout.pepper[:2], layout.pan.center
    return lambda x: y0 + (y1 - y0) * (x - x0) / (x1 - x0)


def _corridor_y(layout: TaskLayout, rng: np.random.Generator):
    line = _corridor_line(layout)
    return lambda x: line(x) + _u(rng, (-CORRIDOR_Y_JITTER, CORRIDOR_Y_JITTER))


def sample_distractors(rng, layout, specs: list[DistractorSpec], count: int,
                       circles: list[tuple[np.ndarray, float]]) -> list[Distractor]:
    placed: list[Distractor] = []
    for k in range(count):
        spec = specs[int(rng.integers(len(specs)))]
        yaw = _u(rng, (0, np.pi))
        in_corridor = k == 0
        where = _place(rng, spec.max_radius() * 0.8 if in_corridor else spec.max_radius(), circles,
                       CORRIDOR_X if in_corridor else (-PLACEABLE[0], PLACEABLE[0]),
                       _corridor_y(layout, rng) if in_corridor else None)
        if where is None:
            continue
        d = spec.sample(rng, (float(where[0]), float(where[1])), yaw)
        circles.append((where, d.footprint_radius))
        placed.append(d)
    return placed


def sample_scene(rng: np.random.Generator, distractors: list[DistractorSpec] | None = None,
                 n_distractors: tuple[int, int] = (1, 3), with_spoon: bool = True) -> Scene:
    """A random scene; `distractors` (specs) given -> n_distractors[0]..[1] of them are placed."""
    seed_hint = int(rng.integers(2**31))
    layout = sample_layout(rng)
    circles = _occupied(layout)
    spoon = None
    if with_spoon:  # the spoon keeps the middle of the corridor free for a distractor
        mid_x = float(np.mean(CORRIDOR_X))
        reserve = (np.array([mid_x, _corridor_line(layout)(mid_x)]), CORRIDOR_RESERVE)
        where = _place(rng, SPOON_RADIUS, circles + [reserve])
        if where is not None:
            spoon = Spoon(center=(float(where[0]), float(where[1])), yaw=_u(rng, (0, np.pi)),
                          length=_u(rng, (0.18, 0.22)))
            circles.append((where, SPOON_RADIUS))
    start = tuple(_u(rng, r) for r in GRIPPER_START)
    placed: list[Distractor] = []
    if distractors:  # drawn last: the same rng state gives the same scene with and without them
        count = int(rng.integers(n_distractors[0], n_distractors[1] + 1))
        placed = sample_distractors(rng, layout, distractors, count, circles)
    return Scene(layout=layout, spoon=spoon, distractors=placed, gripper_start=start, seed=seed_hint)
