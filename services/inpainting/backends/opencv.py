"""Embedded inpainting: OpenCV's Telea fast-marching inpaint on a dilated mask.

The mask is dilated by `DILATE_PX` first: a segmentation mask may miss an object's soft, anti-aliased
rim, and filling from those rim pixels would smear the object's colour back in. One pixel is enough:
on simulator scenes (`python -m services.inpainting.evaluate`) larger dilations eat into the
neighbouring objects and cost 2-5 dB PSNR against the distractor-free render.
"""

from __future__ import annotations

import cv2
import numpy as np

from services.inpainting.backends.base import InpaintingBackend

DILATE_PX = 1          # grow each mask by this many pixels (square structuring element) before filling
INPAINT_RADIUS_PX = 3  # Telea neighbourhood radius


class OpenCVInpainting(InpaintingBackend):
    name = "opencv"

    def __init__(self, dilate_px: int = DILATE_PX, radius_px: int = INPAINT_RADIUS_PX):
        if dilate_px < 0 or radius_px < 1:
            raise ValueError(f"need dilate_px >= 0 and radius_px >= 1, got {dilate_px}, {radius_px}")
        self.dilate_px = dilate_px
        self.radius_px = radius_px
        self._kernel = np.ones((2 * dilate_px + 1, 2 * dilate_px + 1), np.uint8)

    @property
    def model(self) -> str:
        return f"cv2.inpaint-telea(dilate={self.dilate_px}px, radius={self.radius_px}px)"

    def dilated(self, mask: np.ndarray) -> np.ndarray:
        """mask: H,W (nonzero = fill) -> H,W uint8 in {0, 255}, grown by dilate_px."""
        binary = (mask != 0).astype(np.uint8) * 255
        return cv2.dilate(binary, self._kernel) if self.dilate_px else binary

    def inpaint(self, images: np.ndarray, masks: np.ndarray) -> np.ndarray:
        out = images.copy()
        for i, (image, mask) in enumerate(zip(images, masks)):
            if not mask.any():
                continue
            out[i] = cv2.inpaint(np.ascontiguousarray(image), self.dilated(mask), self.radius_px, cv2.INPAINT_TELEA)
        return out
