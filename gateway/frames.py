"""Camera frames of any size brought, once, to the size the spec's stages exchange (H x W of its camera).

`crop` (default): the largest centred window of the target aspect ratio, then a resize; `letterbox`:
the whole frame resized to fit inside, centred on black bars. Shrinking uses area averaging (cv2
INTER_AREA: antialiased, no aliasing of fine texture), enlarging bilinear interpolation. A frame that
already has the size is returned as is, so the 64x64 kitchen path is unchanged bit for bit.

image: h,w,3 uint8 -> H,W,3 uint8.
"""

from __future__ import annotations

import numpy as np


def crop_window(h: int, w: int, height: int, width: int) -> tuple[slice, slice]:
    """The centred window of aspect width/height inside an h x w frame."""
    if w * height > h * width:                       # too wide: cut the sides
        keep = max(1, round(h * width / height))
        x0 = (w - keep) // 2
        return slice(0, h), slice(x0, x0 + keep)
    keep = max(1, round(w * height / width))         # too tall (or exact): cut top and bottom
    y0 = (h - keep) // 2
    return slice(y0, y0 + keep), slice(0, w)


def _resize(image: np.ndarray, height: int, width: int) -> np.ndarray:
    import cv2

    shrink = image.shape[0] * image.shape[1] > height * width
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def fit_frame(image: np.ndarray, height: int, width: int, fit: str = "crop") -> np.ndarray:
    """image: h,w,3 uint8 -> height,width,3 uint8 by `fit` (crop | letterbox)."""
    h, w = image.shape[:2]
    if (h, w) == (height, width):
        return image
    if fit == "crop":
        rows, cols = crop_window(h, w, height, width)
        return np.ascontiguousarray(_resize(np.ascontiguousarray(image[rows, cols]), height, width))
    if fit != "letterbox":
        raise ValueError(f"unknown fit {fit!r}; known: crop, letterbox")
    scale = min(height / h, width / w)
    inner_h, inner_w = max(1, round(h * scale)), max(1, round(w * scale))
    out = np.zeros((height, width, 3), np.uint8)
    y0, x0 = (height - inner_h) // 2, (width - inner_w) // 2
    out[y0:y0 + inner_h, x0:x0 + inner_w] = _resize(image, inner_h, inner_w)
    return out
