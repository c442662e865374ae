"""Camera frames of any size brought, once, to the size the spec's stages exchange (H x W of its camera).

`crop` (default): the largest centred window of the target aspect ratio, then a resize; `letterbox`:
the whole frame resized to fit inside, centred on black bars. Shrinking uses area averaging (cv2
INTER_AREA: antialiased, no aliasing of fine texture), enlarging bilinear interpolation. A frame that
already has the size is returned as is, so the 64x64 kitchen path is unchanged bit for bit.

image: h,w,3 uint8 -> H,W,3 uint8. `frame_map` says where the H x W frame lies in the robot's h x w one, so
boxes found in it (distractor bboxes) go back to the robot's camera pixels (`FrameMap.box_to_camera`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


@dataclass(frozen=True)
class FrameMap:
    """The robot's camera frame (height x width pixels) and where the fitted H x W frame lies in it:
    camera pixel = offset + fitted pixel * scale, per axis (x: columns, y: rows)."""

    height: int
    width: int
    scale_x: float = 1.0
    scale_y: float = 1.0
    offset_x: float = 0.0
    offset_y: float = 0.0

    def box_to_camera(self, bbox: list[int]) -> list[int]:
        """[x0, y0, x1, y1] (x1/y1 exclusive) in fitted-frame pixels -> the smallest box of camera pixels
        covering it, clipped to the camera frame (a letterbox bar holds none of the robot's pixels)."""
        x0, y0, x1, y1 = bbox
        cx0 = min(max(math.floor(self.offset_x + x0 * self.scale_x + 1e-9), 0), self.width - 1)
        cy0 = min(max(math.floor(self.offset_y + y0 * self.scale_y + 1e-9), 0), self.height - 1)
        cx1 = min(max(math.ceil(self.offset_x + x1 * self.scale_x - 1e-9), cx0 + 1), self.width)
        cy1 = min(max(math.ceil(self.offset_y + y1 * self.scale_y - 1e-9), cy0 + 1), self.height)
        return [cx0, cy0, cx1, cy1]


def frame_map(h: int, w: int, height: int, width: int, fit: str = "crop") -> FrameMap:
    """Where `fit_frame` puts an h x w camera frame's pixels in the height x width frame, inverted."""
    if (h, w) == (height, width):
        return FrameMap(h, w)
    if fit == "crop":
        rows, cols = crop_window(h, w, height, width)
        return FrameMap(h, w, (cols.stop - cols.start) / width, (rows.stop - rows.start) / height,
                        float(cols.start), float(rows.start))
    scale = min(height / h, width / w)
    inner_h, inner_w = max(1, round(h * scale)), max(1, round(w * scale))
    y0, x0 = (height - inner_h) // 2, (width - inner_w) // 2
    sx, sy = w / inner_w, h / inner_h
    return FrameMap(h, w, sx, sy, -x0 * sx, -y0 * sy)
