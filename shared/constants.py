"""Constants of the contract between the robot, the gateway and every service.

One place defines each: the simulator, the services and the gateway import them from here.
"""

from __future__ import annotations

# Frames are square RGB uint8 images of this side length (the shipped world model's resolution).
IMAGE_SIZE = 64

# An action is a 3D gripper waypoint in the table frame plus a gripper command:
#   (x, y, z, g): metres; origin at the table-top centre, x to the right as the camera sees it,
#   y away from the camera, z up; g in [0, 1], g > GRIPPER_CLOSE_THRESHOLD means "close".
ACTION_DIM = 4
ACTION_LOW = (-0.6, -0.4, 0.0, 0.0)
ACTION_HIGH = (0.6, 0.4, 0.5, 1.0)
GRIPPER_CLOSE_THRESHOLD = 0.5
# One step moves the gripper in a straight line toward its waypoint, at most this many metres, and then
# applies the gripper command.
MAX_STEP_DISTANCE = 0.45

# Proprioception: the gripper's current position (x, y, z) and whether it is closed (0/1).
PROPRIO_DIM = 4

# The table is about a real kitchen table's top: 1.2 m wide (x) by 0.8 m deep (y), top at z = 0.
TABLE_SIZE = (1.2, 0.8)

# Instance labels every segmentation backend uses.
#   robot: arm and gripper; target: the object to move (green pepper); goal: where it goes (pan);
#   support: surfaces things rest on (cutting board, stove); object: anything else on the table.
LABELS = ("robot", "target", "goal", "support", "object")

# Limits the gateway enforces on a request.
MAX_PLANS = 32
MAX_PLAN_STEPS = 32

# Default loopback ports; settings override them.
DEFAULT_PORTS = {
    "gateway": 8000,
    "world_model": 8001,
    "segmentation": 8002,
    "inpainting": 8003,
    "depth": 8004,
    "verifier": 8005,
}
