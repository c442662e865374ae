"""A push scene: a round pusher, a square block, a goal zone painted on the table, novel distractors.

Table frame: origin at the table centre, x to the right, y up in the top-down image, metres. The
numbers here are specs/push.yaml's (tests/push keep them equal): a 0.6 x 0.6 m table seen by a
96 x 96 orthographic top-down camera (160 px per metre), 2-D waypoint actions capped at MAX_STEP_M.
Instance ids: 0 table, 1 pusher, 2 block, 3 goal zone, distractors from FIRST_DISTRACTOR_ID on.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sim.distractor_spec import DistractorSpec
from sim.scene import Distractor

IMAGE_SIZE = 96
TABLE_HALF = 0.3                  # m: the table is [-0.3, 0.3]^2
PX_PER_M = IMAGE_SIZE / (2 * TABLE_HALF)
MAX_STEP_M = 0.12                 # one action moves the pusher at most this far
PUSHER_RADIUS = 0.035
PUSHER_HEIGHT = 0.04
BLOCK_HALF = 0.045                # the block is a 9 x 9 cm square
BLOCK_HEIGHT = 0.03
GOAL_HALF = 0.09                  # the goal zone is an 18 x 18 cm square
CAMERA_HEIGHT = 1.0               # m above the table: depth = CAMERA_HEIGHT - height of the top surface
HOME = (0.0, -0.22)               # the pusher's default start (specs/push.yaml safety_plan.home)
REACH = TABLE_HALF - PUSHER_RADIUS  # the pusher's centre stays within [-REACH, REACH]^2
IN_ZONE_FRAC = 0.6                # success: this share of the block's area ends inside the goal zone

TABLE_ID, PUSHER_ID, BLOCK_ID, GOAL_ID = 0, 1, 2, 3
FIRST_DISTRACTOR_ID = 7                # the kitchen's (sim.scene), so the bench's masks read both

TABLE_RGB = (206, 202, 192)
PUSHER_RGB = (40, 84, 206)
BLOCK_RGB = (214, 72, 48)
GOAL_RGB = (156, 206, 150)


@dataclass
class PushScene:
    pusher: tuple[float, float]
    block: tuple[float, float, float]          # x, y, yaw (rad)
    goal: tuple[float, float]                  # goal zone centre (axis-aligned square of GOAL_HALF)
    distractors: list[Distractor] = field(default_factory=list)

    def without_distractors(self) -> "PushScene":
        return replace(self, distractors=[])


def block_corners(block: tuple[float, float, float], half: float = BLOCK_HALF) -> np.ndarray:
    """4,2 corner points (m) of the block square."""
    x, y, yaw = block
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    return local @ np.array([[c, s], [-s, c]]) + (x, y)


def random_scene(rng: np.random.Generator, distractors: list[DistractorSpec] | None = None,
                 count: tuple[int, int] = (1, 3)) -> PushScene:
    """Block and goal zone apart, the pusher somewhere free; 1-3 distractors from `distractors`, placed
    clear of the block, the goal zone and the pusher (some between the block and the goal: in the way)."""
    while True:
        block = (*rng.uniform(-0.14, 0.14, 2), float(rng.uniform(-np.pi / 4, np.pi / 4)))
        goal = tuple(rng.uniform(-0.19, 0.19, 2))
        if 0.14 < np.hypot(block[0] - goal[0], block[1] - goal[1]) < 0.27:
            break
    while True:
        pusher = tuple(rng.uniform(-0.25, 0.25, 2))
        if np.hypot(pusher[0] - block[0], pusher[1] - block[1]) > BLOCK_HALF * 1.5 + PUSHER_RADIUS + 0.02:
            break
    scene = PushScene(pusher=(float(pusher[0]), float(pusher[1])), block=tuple(float(v) for v in block),
                      goal=(float(goal[0]), float(goal[1])))
    if distractors:
        n = int(rng.integers(count[0], count[1] + 1))
        for _ in range(n):
            spec = distractors[int(rng.integers(len(distractors)))]
            placed = _place(spec, scene, rng)
            if placed is not None:
                scene.distractors.append(placed)
    return scene


def _place(spec: DistractorSpec, scene: PushScene, rng: np.random.Generator, tries: int = 60) -> Distractor | None:
    radius = spec.max_radius()
    bx, by, _ = scene.block
    gx, gy = scene.goal
    for attempt in range(tries):
        if attempt < tries // 2 and rng.random() < 0.5:  # near the block-goal line: in the way of a push
            t = rng.uniform(0.2, 1.2)
            centre = np.array([bx + t * (gx - bx), by + t * (gy - by)]) + rng.normal(0, 0.05, 2)
        else:
            centre = rng.uniform(-0.25, 0.25, 2)
        if np.any(np.abs(centre) > TABLE_HALF - radius * 0.6):
            continue
        clear = [
            (np.hypot(centre[0] - bx, centre[1] - by), radius + BLOCK_HALF * 1.42 + 0.02),
            (np.hypot(centre[0] - scene.pusher[0], centre[1] - scene.pusher[1]), radius + PUSHER_RADIUS + 0.02),
            (max(abs(centre[0] - gx) - GOAL_HALF, abs(centre[1] - gy) - GOAL_HALF), radius + 0.01),
        ]
        clear += [(np.hypot(centre[0] - d.center[0], centre[1] - d.center[1]), radius + 0.05) for d in scene.distractors]
        if all(dist > need for dist, need in clear):
            return spec.sample(rng, (float(centre[0]), float(centre[1])), float(rng.uniform(0, np.pi)))
    return None
