"""The default in-distribution "safety-check" plan rolled out to find novel distractors.

The paper rolls out a plan the world model has seen countless times, so whatever degrades in its
rollout is the scene's fault, not the plan's. Ours holds the gripper where it is (x, y and the
gripper command unchanged) and lifts it SAFETY_LIFT_M per step, capped at the action space's top:
it never moves toward the table or any object. Without proprioception the gripper's pose is
unknown, so it holds SAFETY_HOME, a pose high above the table centre.
"""

from __future__ import annotations

import numpy as np

from shared.constants import ACTION_HIGH, ACTION_LOW, GRIPPER_CLOSE_THRESHOLD

SAFETY_LIFT_M = 0.01                   # upward step per action (metres)
SAFETY_HOME = (0.0, 0.1, 0.36, 0.0)    # x, y, z, gripper (open) when no proprio is given: the sim's default start


def default_safety_plan(proprio: list[float] | None, steps: int) -> np.ndarray:
    """proprio: gripper x,y,z,closed or None -> plan: steps,4 float32 (every action inside the bounds)."""
    if proprio is None:
        x, y, z, grip = SAFETY_HOME
    else:
        x, y, z, closed = proprio
        grip = 1.0 if closed > GRIPPER_CLOSE_THRESHOLD else 0.0
    lift = z + SAFETY_LIFT_M * np.arange(1, steps + 1)
    plan = np.stack([np.full(steps, x), np.full(steps, y), lift, np.full(steps, grip)], axis=1)
    return np.clip(plan, ACTION_LOW, ACTION_HIGH).astype(np.float32)
