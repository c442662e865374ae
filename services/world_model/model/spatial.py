"""Where an action's waypoint lands in the image, as per-patch features (a calibrated-camera prior).

DINO-WM concatenates a 10-d action embedding to every patch token; from that alone the predictor has
to learn the camera's projection before it can move the arm, which our CPU budget cannot afford. With
the camera's calibration in the config, each patch token also gets
  point: exp(-|c - uv|^2 / 2 sigma^2), uv the waypoint projected into the image, c the patch centre;
  arm:   the same of the distance from c to the image segment from the arm's mount to uv,
  start: (spatial_features=3) the point heat of where the gripper is when the action starts,
so "draw the gripper here, the arm along there, bring what the gripper holds from there" is local or one
attention hop. Shapes: actions B,T,A raw (kitchen: x, y, z, g), starts B,T,position_dims -> features
B,T,P,spatial_features. The first cfg.position_dims action entries are the position; 2-d positions are
points on the table plane (z = 0), e.g. a top-down pusher's.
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
        self.with_start = cfg.spatial_features == 3
        self.position_dims = cfg.position_dims

    def project(self, xyz: torch.Tensor) -> torch.Tensor:
        """xyz: ...,3 world metres (or ...,2 on the table plane, z = 0) -> ...,2 pixel (u right, v down)."""
        if xyz.shape[-1] < 3:
            xyz = torch.cat([xyz, xyz.new_zeros(*xyz.shape[:-1], 3 - xyz.shape[-1])], -1)
        h = torch.cat([xyz, torch.ones_like(xyz[..., :1])], -1) @ self.projection.T
        return h[..., :2] / h[..., 2:].clamp_min(1e-3)

    def heat(self, xyz: torch.Tensor) -> torch.Tensor:
        """xyz: B,T,3 -> B,T,P: a Gaussian around where the point lands in the image."""
        uv = self.project(xyz)[..., None, :]
        return torch.exp(-((self.centres - uv) ** 2).sum(-1) * self.inv_two_sigma2)

    def forward(self, actions: torch.Tensor, starts: torch.Tensor | None = None) -> torch.Tensor:
        """actions: B,T,4 raw; starts: B,T,3 gripper positions when each action starts -> B,T,P,S."""
        pd = self.position_dims
        uv = self.project(actions[..., :pd])[..., None, :]  # B,T,1,2
        seg = uv - self.base_uv  # B,T,1,2
        rel = self.centres - self.base_uv  # P,2
        t = ((rel * seg).sum(-1) / (seg * seg).sum(-1).clamp_min(1e-6)).clamp(0, 1)  # B,T,P
        closest = self.base_uv + t[..., None] * seg
        arm = ((self.centres - closest) ** 2).sum(-1)
        feats = [self.heat(actions[..., :pd]), torch.exp(-arm * self.inv_two_sigma2)]
        if self.with_start:
            if starts is None:
                raise ValueError("spatial_features=3 needs the gripper's start positions")
            feats.append(self.heat(starts))
        return torch.stack(feats, -1)

