"""The default safety-check plan: the spec's rule, defined once in shared.safety (the evaluation code needs it too)."""

from shared.safety import SAFETY_HOME, SAFETY_LIFT_M, default_safety_plan, held_pose

__all__ = ["SAFETY_HOME", "SAFETY_LIFT_M", "default_safety_plan", "held_pose"]
