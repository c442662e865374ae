"""Differentiable image losses. `ssim` mirrors skimage's default (7x7 uniform window, K1=0.01, K2=0.03, sample covariance)."""

from __future__ import annotations

import torch
from torch.nn import functional as F


def ssim(x: torch.Tensor, y: torch.Tensor, win: int = 7) -> torch.Tensor:
    """x, y: N,C,H,W in [0,1] -> mean SSIM (scalar), per channel then averaged, border-cropped like skimage."""
    c1, c2 = 0.01**2, 0.03**2
    cov_norm = win * win / (win * win - 1)
    def pool(t: torch.Tensor) -> torch.Tensor:  # separable 7x7 mean, valid region only (skimage crops the border)
        return F.avg_pool2d(F.avg_pool2d(t, (win, 1), stride=1), (1, win), stride=1)

    mx, my = pool(x), pool(y)
    vx = cov_norm * (pool(x * x) - mx * mx)
    vy = cov_norm * (pool(y * y) - my * my)
    vxy = cov_norm * (pool(x * y) - mx * my)
    s = ((2 * mx * my + c1) * (2 * vxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    return s.mean()


def pixel_loss(pred: torch.Tensor, target: torch.Tensor, ssim_weight: float) -> torch.Tensor:
    """pred, target: ...,3,H,W in [-1,1] -> MSE + ssim_weight * (1 - SSIM)."""
    loss = F.mse_loss(pred, target)
    if ssim_weight > 0:
        p, t = (pred.flatten(0, -4) + 1) / 2, (target.flatten(0, -4) + 1) / 2
        loss = loss + ssim_weight * (1 - ssim(p, t))
    return loss


def motion_loss(pred: torch.Tensor, target: torch.Tensor, previous: torch.Tensor, threshold: float = 0.08,
                with_predicted: bool = False) -> torch.Tensor:
    """MSE restricted to the pixels that change between `previous` and `target` (dilated 1 px).

    pred, target, previous: N,3,H,W in [-1,1]. The moving arm and a carried pepper cover a few percent of
    a frame, so a plain pixel loss is dominated by the static table; this term weighs where the arm was
    and where it is now equally with the rest of the frame (normalised by the moving area).
    with_predicted: also the pixels the prediction changes, so motion that does not happen (a pepper
    lifted by a grasp that missed) weighs as much as motion that is missed.
    """
    moving = (target - previous).abs().amax(dim=1, keepdim=True) > threshold
    if with_predicted:
        moving = moving | ((pred.detach() - previous).abs().amax(dim=1, keepdim=True) > threshold)
    moving = moving.float()
    moving = F.max_pool2d(moving, 3, stride=1, padding=1)
    err = ((pred - target) ** 2).mean(dim=1, keepdim=True)
    return (err * moving).sum() / moving.sum().clamp_min(1.0)


def dominant_colour_mask(images: torch.Tensor, channel: int, margin: float) -> torch.Tensor:
    """images: N,3,H,W in [-1,1] -> N,1,H,W bool: pixels whose `channel` exceeds both others by `margin`
    (in [0,1] units)."""
    x = (images + 1) / 2
    others = [c for c in range(3) if c != channel]
    return (x[:, channel] - torch.maximum(x[:, others[0]], x[:, others[1]]) > margin)[:, None]


def target_loss(pred: torch.Tensor, target: torch.Tensor, channel: int = 1, margin: float = 0.15) -> torch.Tensor:
    """MSE over the pixels where the truth or the prediction shows the task object (dilated 1 px),
    recognised by its colour: in our training scenes the pepper is the only green-dominant thing.

    pred, target: N,3,H,W in [-1,1]. The pepper covers about 10 of 4096 pixels, so every other loss lets
    the model hedge (fade it, or leave it in the pan every demo ends in); this term weighs a pepper that is
    missing where it lies and one drawn where it is not as much as the rest of the frame.
    """
    where = dominant_colour_mask(target, channel, margin) | dominant_colour_mask(pred.detach(), channel, margin)
    where = F.max_pool2d(where.float(), 3, stride=1, padding=1)
    err = ((pred - target) ** 2).mean(dim=1, keepdim=True)
    return (err * where).sum() / where.sum().clamp_min(1.0)
