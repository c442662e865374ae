"""The simulator's calibrated camera as the world model's training config takes it (`camera_projection: sim`)."""

from __future__ import annotations

import numpy as np

from sim.camera import Camera, CameraParams
from sim.robot import SHOULDER


def sim_camera_projection(image_size: int) -> tuple[list[list[float]], list[float]]:
    """The simulator's calibrated camera as a 3x4 projection (for `image_size` pixels) and the arm's mount."""
    cam = Camera(CameraParams(image_size=image_size))
    rot = np.stack([cam.right, cam.up, cam.forward])  # world -> camera axes
    f = image_size / (2 * cam.tan_half)
    intrinsics = np.array([[f, 0, image_size / 2], [0, -f, image_size / 2], [0, 0, 1.0]])
    extrinsics = np.hstack([rot, -rot @ cam.position[:, None]])
    return (intrinsics @ extrinsics).tolist(), [float(v) for v in SHOULDER]
