"""Image-quality metrics on uint8 frame batches (numpy + scikit-image only; no torch).

SSIM is skimage's structural_similarity(channel_axis=-1, data_range=255) with its default 7x7 window;
PSNR uses data_range 255 and is capped at `PSNR_CAP` dB for identical frames.
"""

from __future__ import annotations

import numpy as np
from skimage.metrics import structural_similarity

PSNR_CAP = 100.0


def _check(pred: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, target = np.asarray(pred), np.asarray(target)
    if pred.shape != target.shape or pred.ndim < 3 or pred.shape[-1] != 3:
        raise ValueError(f"expected matching ...,H,W,3 frames, got {pred.shape} and {target.shape}")
    return pred.reshape(-1, *pred.shape[-3:]), target.reshape(-1, *target.shape[-3:])


def ssim(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """pred, target: ...,H,W,3 uint8 -> SSIM per frame, shape `...`."""
    p, t = _check(pred, target)
    vals = [structural_similarity(a, b, channel_axis=-1, data_range=255) for a, b in zip(p, t)]
    return np.asarray(vals, dtype=np.float64).reshape(np.shape(pred)[:-3])


def psnr(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """pred, target: ...,H,W,3 uint8 -> PSNR in dB per frame, shape `...` (capped at PSNR_CAP)."""
    p, t = _check(pred, target)
    mse = ((p.astype(np.float64) - t.astype(np.float64)) ** 2).mean(axis=(1, 2, 3))
    with np.errstate(divide="ignore"):
        vals = np.where(mse > 0, 10 * np.log10(255.0**2 / np.maximum(mse, 1e-12)), PSNR_CAP)
    return np.minimum(vals, PSNR_CAP).reshape(np.shape(pred)[:-3])


def by_step(values: np.ndarray) -> list[float]:
    """values: N,T per-frame metric -> list of T means over N (step 1 first)."""
    return [float(v) for v in np.asarray(values).mean(axis=0)]
