"""Depth-aware compositing of reinserted distractor layers into predicted frames (pure numpy).

The world model rolled the plans out from the inpainted observation, so its frames show no
distractor. Each distractor layer (its pixels, alpha mask and per-pixel depth, all cut from the
ORIGINAL observation) is drawn into every predicted frame with a z-buffer: a layer pixel wins
where the layer is nearer than what the frame shows there (depth: larger is farther). A gripper
passing in front of a box stays visible; one passing behind it is hidden.

Shapes (letters as in shared.contracts): frames ...,H,W,3 uint8; depth ...,H,W float32 (any
leading batch dims, e.g. K,T); a layer's rgb H,W,3 uint8, mask H,W bool, depth H,W float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DistractorLayer:
    """One distractor instance cut out of the observation."""

    id: int            # its id in the observation's id map
    label: str         # its segmentation label
    rgb: np.ndarray    # H,W,3 uint8: the observation's pixels (only those under `mask` are used)
    mask: np.ndarray   # H,W bool: where the layer is
    depth: np.ndarray  # H,W float32: the observation's depth (only valid under `mask`)


def composite(frames: np.ndarray, depth: np.ndarray, layers: list[DistractorLayer]) -> np.ndarray:
    """frames: ...,H,W,3 uint8, depth: ...,H,W float32 -> composited ...,H,W,3 uint8 (a new array).

    Layers are drawn back to front (farthest median depth first) against a z-buffer that starts as
    the frame's depth, so overlapping layers also occlude each other correctly.
    """
    if frames.shape[:-1] != depth.shape or frames.shape[-1] != 3:
        raise ValueError(f"frames {frames.shape} and depth {depth.shape} do not match (want ...,H,W,3 and ...,H,W)")
    out = frames.copy()
    if not layers:
        return out
    zbuf = depth.astype(np.float32, copy=True)
    for layer in sorted(layers, key=_median_depth, reverse=True):
        if layer.mask.shape != depth.shape[-2:] or layer.rgb.shape != frames.shape[-3:]:
            raise ValueError(f"layer {layer.id}: mask {layer.mask.shape} / rgb {layer.rgb.shape} do not fit the frames")
        visible = layer.mask & (layer.depth < zbuf)          # ...,H,W by broadcasting the H,W layer
        out[visible] = np.broadcast_to(layer.rgb, out.shape)[visible]
        zbuf = np.where(visible, layer.depth, zbuf)
    return out


def _median_depth(layer: DistractorLayer) -> float:
    values = layer.depth[layer.mask]
    return float(np.median(values)) if values.size else float("inf")
