"""Where an action's waypoint lands in the image, as per-patch features (a calibrated-camera prior).

DINO-WM concatenates a 10-d action embedding to every patch token; from that alone the predictor has
to learn the camera's projection before it can move the arm, which our CPU budget cannot afford. With
the camera's calibration in the config, each patch token also gets
  point: exp(-|c - uv|^2 / 2 sigma^2), uv the waypoint projected into the image, c the patch centre;
  arm:   the same of the distance from c to the image segment from the arm's mount to uv,
so "draw the gripper here, the arm along there" is a local decision. Shapes: actions B,T,4 raw
(x, y, z, g) -> features B,T,P,2.
"""

from __future__ import annotations

import torch
from torch import nn

from services.world_model.model.config import WorldModelConfig


class SpatialActionFeatures(nn.Module):
    def __init__(self, cfg: WorldModelConfig):
        super().__init__()
        if not isinstance(cfg.camera_projection, list) or not isinstance(cfg.robot_base, list):
            raise ValueError("SpatialActionFeatures needs a numeric camera_projection and robot_base")
        self.register_buffer("projection", torch.tensor(cfg.camera_projection, dtype=torch.float32))  # 3,4
        cell = cfg.image_size / cfg.grid
        centres = (torch.arange(cfg.grid, dtype=torch.float32) + 0.5) * cell
        rows, cols = torch.meshgrid(centres, centres, indexing="ij")
        self.register_buffer("centres", torch.stack([cols.flatten(), rows.flatten()], -1))  # P,2 (u, v)
        self.register_buffer("base_uv", self.project(torch.tensor(cfg.robot_base, dtype=torch.float32)))  # 2
        self.inv_two_sigma2 = 1.0 / (2 * cfg.spatial_sigma_px**2)

    def project(self, xyz: torch.Tensor) -> torch.Tensor:
        """xyz: ...,3 world metres -> ...,2 pixel (u right, v down)."""
        h = torch.cat([xyz, torch.ones_like(xyz[..., :1])], -1) @ self.projection.T
        return h[..., :2] / h[..., 2:].clamp_min(1e-3)

    def forward(self, actions: torch.Tensor) -> torch.Tensor:
        """actions: B,T,4 raw -> B,T,P,2."""
        uv = self.project(actions[..., :3])[..., None, :]  # B,T,1,2
        point = ((self.centres - uv) ** 2).sum(-1)
        seg = uv - self.base_uv  # B,T,1,2
        rel = self.centres - self.base_uv  # P,2
        t = ((rel * seg).sum(-1) / (seg * seg).sum(-1).clamp_min(1e-6)).clamp(0, 1)  # B,T,P
        closest = self.base_uv + t[..., None] * seg
        arm = ((self.centres - closest) ** 2).sum(-1)
        return torch.stack([torch.exp(-point * self.inv_two_sigma2), torch.exp(-arm * self.inv_two_sigma2)], -1)


def sim_camera_projection(image_size: int) -> tuple[list[list[float]], list[float]]:
    """The simulator's calibrated camera as a 3x4 projection (for `image_size` pixels) and the arm's mount."""
    import numpy as np

    from sim.camera import Camera, CameraParams
    from sim.robot import SHOULDER

    cam = Camera(CameraParams(image_size=image_size))
    rot = np.stack([cam.right, cam.up, cam.forward])  # world -> camera axes
    f = image_size / (2 * cam.tan_half)
    intrinsics = np.array([[f, 0, image_size / 2], [0, -f, image_size / 2], [0, 0, 1.0]])
    extrinsics = np.hstack([rot, -rot @ cam.position[:, None]])
    return (intrinsics @ extrinsics).tolist(), [float(v) for v in SHOULDER]
