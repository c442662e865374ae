"""Observation, action and proprio encoders.

`ObservationEncoder` is the interface a frozen DINOv2 backbone can implement later; `ConvPatchEncoder`
is the embedded default, a small conv net trained with the world model.
"""

from __future__ import annotations

import abc

import torch
from torch import nn

from services.world_model.model.config import WorldModelConfig


class ObservationEncoder(nn.Module, abc.ABC):
    """Maps frames to a grid of patch latents. Subclasses set `latent_dim`, `num_patches`, `trainable`."""

    latent_dim: int
    num_patches: int
    trainable: bool = True

    @abc.abstractmethod
    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """obs: B,T,3,H,W float in [-1,1] -> latents: B,T,P,D (P patches in row-major grid order)."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.encode(obs)


class ResBlock(nn.Module):
    """x + conv(silu(conv(silu(x)))), 3x3, same channels."""

    def __init__(self, ch: int):
        super().__init__()
        self.conv1 = nn.Conv2d(ch, ch, 3, padding=1)
        self.conv2 = nn.Conv2d(ch, ch, 3, padding=1)
        nn.init.zeros_(self.conv2.weight)
        nn.init.zeros_(self.conv2.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv2(nn.functional.silu(self.conv1(nn.functional.silu(x))))


class ConvPatchEncoder(ObservationEncoder):
    """Stride-2 4x4 convs down to a `grid` x `grid` map of `latent_dim` features, layer-normed per patch.

    The per-patch LayerNorm (no affine) fixes the latent scale so the latent prediction loss cannot be
    lowered by shrinking the latents (our encoder trains, unlike DINO-WM's frozen DINOv2).
    """

    def __init__(self, cfg: WorldModelConfig):
        super().__init__()
        self.latent_dim = cfg.latent_dim
        self.num_patches = cfg.num_patches
        chans = (3, *cfg.encoder_channels)
        layers: list[nn.Module] = []
        for c_in, c_out in zip(chans[:-1], chans[1:]):
            layers += [nn.Conv2d(c_in, c_out, 4, stride=2, padding=1), nn.SiLU()]
        layers += [ResBlock(chans[-1]), nn.Conv2d(chans[-1], cfg.latent_dim, 4, stride=2, padding=1)]
        layers += [ResBlock(cfg.latent_dim)]
        self.net = nn.Sequential(*layers)
        self.norm = nn.LayerNorm(cfg.latent_dim, elementwise_affine=False)

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """obs: B,T,3,H,W float in [-1,1] -> latents: B,T,P,D."""
        b, t = obs.shape[:2]
        feat = self.net(obs.flatten(0, 1))  # B*T,D,g,g
        tokens = feat.flatten(2).transpose(1, 2)  # B*T,P,D
        return self.norm(tokens).unflatten(0, (b, t))


class VectorEncoder(nn.Module):
    """DINO-WM's action/proprio encoder: a per-timestep linear map (Conv1d k=1). x: B,T,in -> B,T,emb."""

    def __init__(self, in_dim: int, emb_dim: int):
        super().__init__()
        self.proj = nn.Linear(in_dim, emb_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x)
