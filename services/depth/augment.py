"""Training-time image augmentations that mimic the world model's predicted frames.

The depth net runs on decoded world-model predictions, which are blurry and slightly noisy, so a
share of each batch is blurred (Gaussian or down-up resampling), noised and colour-jittered.
A horizontal flip is geometry-preserving here: the camera sits on the table's centre line (x = 0).

    x: N,3,H,W float in [0, 1]    log_depth: N,H,W    weight: N,H,W
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

BLUR_SIGMAS = (0.6, 1.0, 1.5)
BLUR_SHARE = 0.5          # share of the batch that gets some kind of blur
NOISE_STD = 0.03          # max per-image Gaussian noise std (in [0, 1] units)
JITTER = 0.12             # max brightness / contrast change


def gaussian_blur(x: torch.Tensor, sigma: float) -> torch.Tensor:
    radius = max(1, int(round(2.5 * sigma)))
    t = torch.arange(-radius, radius + 1, dtype=x.dtype)
    k = torch.exp(-(t**2) / (2 * sigma**2))
    k = k / k.sum()
    c = x.shape[1]
    x = F.conv2d(F.pad(x, (radius, radius, 0, 0), mode="replicate"), k.view(1, 1, 1, -1).repeat(c, 1, 1, 1), groups=c)
    return F.conv2d(F.pad(x, (0, 0, radius, radius), mode="replicate"), k.view(1, 1, -1, 1).repeat(c, 1, 1, 1), groups=c)


def down_up(x: torch.Tensor, factor: int = 2) -> torch.Tensor:
    size = x.shape[-1]
    small = F.interpolate(x, size=size // factor, mode="area")
    return F.interpolate(small, size=size, mode="bilinear", align_corners=False)


def augment(x: torch.Tensor, log_depth: torch.Tensor, weight: torch.Tensor, gen: torch.Generator):
    """Random flip, blur, colour jitter and noise on a batch -> (x, log_depth, weight)."""
    n = len(x)
    flip = torch.rand(n, generator=gen) < 0.5
    x, log_depth, weight = x.clone(), log_depth.clone(), weight.clone()
    x[flip], log_depth[flip], weight[flip] = x[flip].flip(-1), log_depth[flip].flip(-1), weight[flip].flip(-1)
    kind = torch.randint(0, len(BLUR_SIGMAS) + 1, (n,), generator=gen)
    blurred = torch.rand(n, generator=gen) < BLUR_SHARE
    for k, sigma in enumerate(BLUR_SIGMAS):
        sel = blurred & (kind == k)
        if sel.any():
            x[sel] = gaussian_blur(x[sel], sigma)
    sel = blurred & (kind == len(BLUR_SIGMAS))
    if sel.any():
        x[sel] = down_up(x[sel])
    gain = 1 + (torch.rand(n, 1, 1, 1, generator=gen) * 2 - 1) * JITTER
    bias = (torch.rand(n, 1, 1, 1, generator=gen) * 2 - 1) * JITTER / 2
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * gain + mean + bias
    noise_std = torch.rand(n, 1, 1, 1, generator=gen) * NOISE_STD
    x = x + torch.randn(x.shape, generator=gen) * noise_std
    return x.clamp(0, 1), log_depth, weight
