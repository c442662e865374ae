"""Latent grid -> image decoder (transposed convs), trained on reconstruction."""

from __future__ import annotations

import torch
from torch import nn

from services.world_model.model.config import WorldModelConfig
from services.world_model.model.encoders import ResBlock


class ConvDecoder(nn.Module):
    """latents: B,T,P,D -> images: B,T,3,H,W in [-1,1] (tanh)."""

    def __init__(self, cfg: WorldModelConfig):
        super().__init__()
        self.grid = cfg.grid
        chans = (*cfg.decoder_channels, cfg.decoder_channels[-1] // 2)
        layers: list[nn.Module] = [nn.Conv2d(cfg.latent_dim, chans[0], 3, padding=1), ResBlock(chans[0])]
        for i, (c_in, c_out) in enumerate(zip(chans[:-1], chans[1:])):
            layers += [nn.SiLU(), nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1)]
            if i == 0 and cfg.decoder_res_up:
                layers += [ResBlock(c_out)]
        layers += [nn.SiLU(), nn.Conv2d(chans[-1], 3, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, latents: torch.Tensor) -> torch.Tensor:
        """latents: B,T,P,D -> B,T,3,H,W in [-1,1]."""
        b, t, p, d = latents.shape
        grid = latents.flatten(0, 1).transpose(1, 2).reshape(b * t, d, self.grid, self.grid)
        return torch.tanh(self.net(grid)).unflatten(0, (b, t))
