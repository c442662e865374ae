"""Masks and layers cut from the observation's segmentation (pure numpy).

id_map: H,W int32 (0 = background); masks: H,W bool; rgb: H,W,3 uint8; depth: H,W float32.
"""

from __future__ import annotations

import numpy as np

from gateway.compositing import DistractorLayer
from shared.contracts import Instance


def inpaint_dilation_px(shape: tuple[int, ...]) -> int:
    """How many pixels the inpainting mask grows beyond the distractors' segments, so their soft edges and
    contact shadows are filled in too: min(H, W) / 32 (2 px at the kitchen's 64 px frames)."""
    return max(1, round(min(shape[:2]) / 32))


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


def inpaint_mask(id_map: np.ndarray, ids: list[int], radius: int | None = None) -> np.ndarray:
    """The union of the `ids` segments, dilated (default: inpaint_dilation_px): H,W uint8 (1 = fill in)."""
    radius = inpaint_dilation_px(id_map.shape) if radius is None else radius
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
