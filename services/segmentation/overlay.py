"""The numbered mask overlay shown to a VLM (paper, appendix "Novel Distractor Identification").

The frame is upscaled (nearest) to `OVERLAY_SIZE`, each instance is tinted with its own colour and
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
    """image: H,W,3 uint8, id_map: H,W int32 -> OVERLAY_SIZE,OVERLAY_SIZE,3 uint8 numbered overlay."""
    size = (OVERLAY_SIZE, OVERLAY_SIZE)
    big = cv2.resize(image, size, interpolation=cv2.INTER_NEAREST).astype(np.float32)
    ids = cv2.resize(id_map.astype(np.int32), size, interpolation=cv2.INTER_NEAREST)
    tints = np.zeros_like(big)
    for inst in instances:
        tints[ids == inst.id] = tint_of(inst.id)
    covered = (ids > 0)[..., None]
    out = np.where(covered, (1 - TINT_ALPHA) * big + TINT_ALPHA * tints, big).astype(np.uint8)
    scale = OVERLAY_SIZE / image.shape[0]
    for inst in instances:
        mask = (ids == inst.id).astype(np.uint8)
        if not mask.any():
            continue
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, tint_of(inst.id), 1)
        _draw_number(out, str(inst.id), _label_point(mask), font_scale=0.35 * scale / 2)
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
