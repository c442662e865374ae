"""The numbered mask overlay shown to a VLM (paper, appendix "Novel Distractor Identification").

The frame is upscaled (by pixel repetition) to `OVERLAY_SIZE`, each instance is tinted with its own colour and
outlined, and its id is written at the point of the mask farthest from its outline (inside even for
a ring-shaped mask, unlike the centroid).
"""

from __future__ import annotations

import cv2
import numpy as np

from shared.contracts import Instance

OVERLAY_SIZE = 256       # px side of the overlay image
TINT_ALPHA = 0.45        # weight of the instance colour over the frame
_COLOURS = np.array([    # distinct tints, cycled by instance id
    (230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180),
    (70, 240, 240), (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128), (220, 190, 255),
], np.float32)


def tint_of(instance_id: int) -> tuple[int, int, int]:
    return tuple(int(c) for c in _COLOURS[(instance_id - 1) % len(_COLOURS)])


def render_overlay(image: np.ndarray, id_map: np.ndarray, instances: list[Instance]) -> np.ndarray:
    """image: H,W,3 uint8, id_map: H,W int32 -> OVERLAY_SIZE,OVERLAY_SIZE,3 uint8 numbered overlay.

    Masks, outlines and label points are found at the frame's resolution and scaled up."""
    scale = OVERLAY_SIZE // image.shape[0]
    size = (image.shape[1] * scale, image.shape[0] * scale)
    tints = np.zeros((int(id_map.max(initial=0)) + 1, 3), np.uint8)
    for inst in instances:
        if inst.id < len(tints):
            tints[inst.id] = tint_of(inst.id)
    small = cv2.addWeighted(image, 1 - TINT_ALPHA, tints[id_map], TINT_ALPHA, 0)        # H,W,3 tinted
    small = np.where((id_map > 0)[..., None], small, image)
    out = cv2.resize(small, size, interpolation=cv2.INTER_NEAREST)
    for inst in instances:
        mask = (id_map == inst.id).astype(np.uint8)
        if not mask.any():
            continue
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        scaled = [c * scale + scale // 2 for c in contours]
        cv2.drawContours(out, scaled, -1, tint_of(inst.id), 1)
        x, y = _label_point(mask)
        _draw_number(out, str(inst.id), (x * scale + scale // 2, y * scale + scale // 2), font_scale=0.35 * scale / 2)
    return out


def _label_point(mask: np.ndarray) -> tuple[int, int]:
    """mask: H,W uint8 -> (x, y) of the mask pixel farthest from the mask's outline."""
    distance = cv2.distanceTransform(np.pad(mask, 1), cv2.DIST_L2, 3)[1:-1, 1:-1]
    y, x = np.unravel_index(int(np.argmax(distance)), distance.shape)
    return int(x), int(y)


def _draw_number(canvas: np.ndarray, text: str, centre: tuple[int, int], font_scale: float) -> None:
    font = cv2.FONT_HERSHEY_SIMPLEX
    (w, h), _ = cv2.getTextSize(text, font, font_scale, 1)
    origin = (int(np.clip(centre[0] - w // 2, 0, canvas.shape[1] - w)), int(np.clip(centre[1] + h // 2, h, canvas.shape[0] - 1)))
    cv2.putText(canvas, text, origin, font, font_scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(canvas, text, origin, font, font_scale, (255, 255, 255), 1, cv2.LINE_AA)
