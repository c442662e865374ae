"""A compact U-Net: rgb: N,H,W,3 uint8 -> depth: N,H,W float32 metres (larger is farther)."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from services.depth.model.config import DepthNetConfig


def _block(c_in: int, c_out: int) -> nn.Sequential:
    """Two 3x3 conv + GroupNorm + SiLU at one resolution."""
    groups = max(1, c_out // 8)
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1), nn.GroupNorm(groups, c_out), nn.SiLU(),
        nn.Conv2d(c_out, c_out, 3, padding=1), nn.GroupNorm(groups, c_out), nn.SiLU(),
    )


class DepthUNet(nn.Module):
    def __init__(self, cfg: DepthNetConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.widths
        self.down = nn.ModuleList([_block(cfg.in_channels, w[0])])
        self.down.extend(_block(w[i - 1], w[i]) for i in range(1, len(w)))
        self.up = nn.ModuleList(_block(w[i + 1] + w[i], w[i]) for i in reversed(range(len(w) - 1)))
        self.head = nn.Conv2d(w[0], 1, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        size = cfg.image_size
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, size), torch.linspace(-1, 1, size), indexing="ij")
        self.register_buffer("coords", torch.stack([xs, ys])[None], persistent=False)  # 1,2,H,W
        self.register_buffer("prior_log", torch.zeros(size, size))                      # H,W log metres

    def set_prior(self, depth: torch.Tensor) -> None:
        """depth: H,W metres of the empty scene (the offsets' reference)."""
        self.prior_log.copy_(torch.log(depth.float()))

    def forward_log(self, x: torch.Tensor) -> torch.Tensor:
        """x: N,3,H,W float in [0, 1] -> N,H,W log-depth offset from `prior_log`."""
        h = (x - 0.5) * 2
        if self.cfg.coord_channels:
            prior = self.prior_log - self.prior_log.mean()
            extra = torch.cat([self.coords, prior[None, None]], dim=1)
            h = torch.cat([h, extra.expand(len(h), -1, -1, -1)], dim=1)
        skips = []
        for i, block in enumerate(self.down):
            h = block(h if i == 0 else F.max_pool2d(h, 2))
            skips.append(h)
        for block, skip in zip(self.up, reversed(skips[:-1])):
            h = F.interpolate(h, scale_factor=2, mode="bilinear", align_corners=False)
            h = block(torch.cat([h, skip], dim=1))
        return self.head(h)[:, 0]

    def to_depth(self, log_offset: torch.Tensor) -> torch.Tensor:
        """N,H,W log-depth offset -> N,H,W metres."""
        cfg = self.cfg
        return torch.exp(log_offset + self.prior_log).clamp(cfg.depth_min, cfg.depth_max)

    @torch.no_grad()
    def predict(self, rgb: torch.Tensor) -> torch.Tensor:
        """rgb: N,H,W,3 uint8 -> depth: N,H,W float32 metres."""
        x = rgb.permute(0, 3, 1, 2).float() / 255.0
        return self.to_depth(self.forward_log(x))


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
