"""The default in-distribution "safety-check" plan rolled out to find novel distractors.

The paper rolls out a plan the world model has seen countless times, so whatever degrades in its
rollout is the scene's fault, not the plan's. The spec's rule `hold_and_lift` (kitchen) holds the
robot where it is (every axis but `lift_axis` unchanged; the gripper axis keeps the gripper's state)
and raises `lift_axis` by `lift` per step, capped at the action space's bounds: it never moves toward
the table or any object. The rule `hold` (a planar pusher: nothing to lift) holds every axis where the robot
is for every step. Without proprioception the pose is unknown, so it holds the spec's `home`.
"""

from __future__ import annotations

import numpy as np

from shared.settings import get_settings
from shared.spec import TaskSpec, spec_of

# The kitchen spec's values (specs/kitchen.yaml safety_plan), kept for the tests that compare them.
SAFETY_LIFT_M = 0.01                   # upward step per action (metres)
SAFETY_HOME = (0.0, 0.1, 0.36, 0.0)    # x, y, z, gripper (open) when no proprio is given: the sim's default start


def held_pose(proprio: list[float] | None, spec: TaskSpec) -> np.ndarray:
    """The action that holds the robot still: A float64, from proprio entries named like the action axes
    (the gripper axis from a `closed` entry, by the spec's threshold), else the spec's home."""
    rule, action = spec.safety_plan, spec.action
    pose = np.asarray(rule.home, np.float64)
    if proprio is None:
        return pose
    values = dict(zip(spec.proprio.names, proprio))
    for i, axis in enumerate(action.axes):
        if axis.name in values:
            pose[i] = values[axis.name]
        elif axis.name == action.gripper_axis and "closed" in values:
            pose[i] = 1.0 if values["closed"] > (action.gripper_close_threshold or 0.5) else 0.0
    return pose


def default_safety_plan(proprio: list[float] | None, steps: int, spec: TaskSpec | None = None) -> np.ndarray:
    """proprio (spec.proprio names) or None -> plan: steps,A float32 (every action inside the spec's bounds)."""
    spec = spec or spec_of(get_settings())
    rule = spec.safety_plan
    plan = np.repeat(held_pose(proprio, spec)[None], steps, axis=0)
    if rule.rule == "hold_and_lift":
        lift = spec.action.names.index(rule.lift_axis)
        plan[:, lift] += rule.lift * np.arange(1, steps + 1)
    return np.clip(plan, spec.action.low, spec.action.high).astype(np.float32)
