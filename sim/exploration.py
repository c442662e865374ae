"""Random exploration trajectories: random waypoints in the workspace, biased toward the pepper
and the pan, with random gripper toggles (so that grasps and drops sometimes happen)."""

from __future__ import annotations

import numpy as np

from shared.constants import ACTION_HIGH, ACTION_LOW
from sim.scene import TaskLayout

WORKSPACE = ((-0.5, 0.5), (-0.32, 0.32), (0.03, 0.42))   # x, y, z ranges of uniform waypoints
REGION_WEIGHTS = {"pepper": 0.4, "pan": 0.25, "anywhere": 0.35}
NEAR_PEPPER_XY, NEAR_PAN_XY = 0.03, 0.06                  # std of waypoints around each region
TOGGLE_PROB = 0.25
GRASP_HEIGHT_PROB = 0.5                                   # near the pepper, go to its height
GRASP_ATTEMPT_PROB = 0.3                                  # ... then open there and close next step
CLOSED, OPENED = 0.9, 0.1                                 # gripper commands either side of the threshold


def explore_trajectory(layout: TaskLayout, rng: np.random.Generator, start: np.ndarray, steps: int = 24) -> np.ndarray:
    """-> actions: steps,4 float32."""
    regions = list(REGION_WEIGHTS)
    weights = np.array([REGION_WEIGHTS[r] for r in regions])
    px, py, pz = layout.pepper
    cx, cy = layout.pan.center
    closed = False
    position = np.asarray(start[:3], dtype=np.float64)
    actions = []
    pending_grasp = False
    for _ in range(steps):
        if pending_grasp:                                       # close where we went down to
            pending_grasp = False
            closed = True
            actions.append(np.r_[position, CLOSED])
            continue
        region = regions[int(rng.choice(len(regions), p=weights / weights.sum()))]
        if region == "pepper":
            xy = np.array([px, py]) + rng.normal(0, NEAR_PEPPER_XY, 2)
            at_grasp_height = rng.random() < GRASP_HEIGHT_PROB
            z = pz + rng.uniform(-0.005, 0.01) if at_grasp_height else rng.uniform(0.1, 0.3)
            target = np.r_[xy, z]
            if at_grasp_height and rng.random() < GRASP_ATTEMPT_PROB:
                closed, pending_grasp = False, True
                actions.append(np.r_[target, OPENED])
                position = target
                continue
        elif region == "pan":
            target = np.r_[np.array([cx, cy]) + rng.normal(0, NEAR_PAN_XY, 2), rng.uniform(0.16, 0.35)]
        else:
            target = np.array([rng.uniform(*r) for r in WORKSPACE])
        if rng.random() < 0.3:                                  # sometimes a small move only
            target = position + (target - position) * rng.uniform(0.2, 0.6)
        if rng.random() < TOGGLE_PROB:
            closed = not closed
        actions.append(np.r_[target, CLOSED if closed else OPENED])
        position = target
    return np.clip(np.asarray(actions), ACTION_LOW, ACTION_HIGH).astype(np.float32)

