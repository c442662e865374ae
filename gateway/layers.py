"""Masks and layers cut from the observation's segmentation (pure numpy).

id_map: H,W int32 (0 = background); masks: H,W bool; rgb: H,W,3 uint8; depth: H,W float32.
"""

from __future__ import annotations

import numpy as np

from gateway.compositing import DistractorLayer
from shared.constants import IMAGE_SIZE
from shared.contracts import Instance

# The inpainting mask grows by this many pixels beyond the distractors' segments, so their soft
# edges and contact shadows are filled in too (2 px at the 64 px frame size).
INPAINT_DILATION_PX = max(1, round(IMAGE_SIZE / 32))


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """mask: H,W bool -> H,W bool grown by a disc of `radius` pixels."""
    out = mask.copy()
    height, width = mask.shape
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if (dy or dx) and dy * dy + dx * dx <= radius * radius:
                ys, yd = (slice(0, height - dy), slice(dy, height)) if dy >= 0 else (slice(-dy, height), slice(0, height + dy))
                xs, xd = (slice(0, width - dx), slice(dx, width)) if dx >= 0 else (slice(-dx, width), slice(0, width + dx))
                out[yd, xd] |= mask[ys, xs]
    return out


def inpaint_mask(id_map: np.ndarray, ids: list[int], radius: int = INPAINT_DILATION_PX) -> np.ndarray:
    """The union of the `ids` segments, dilated: H,W uint8 (1 = fill in), as the inpainting contract wants."""
    return dilate(np.isin(id_map, ids), radius).astype(np.uint8)


def cut_layers(
    observation: np.ndarray, id_map: np.ndarray, depth: np.ndarray, instances: list[Instance], ids: list[int]
) -> list[DistractorLayer]:
    """One layer per distractor id: the observation's own pixels and per-pixel depth under its segment."""
    labels = {inst.id: inst.label for inst in instances}
    layers = []
    for mask_id in ids:
        mask = id_map == mask_id
        layers.append(DistractorLayer(
            id=mask_id, label=labels.get(mask_id, "object"), rgb=observation, mask=mask,
            depth=np.where(mask, depth, 0.0).astype(np.float32),
        ))
    return layers
