"""Where a world model's blurred block is (push_to_zone, with `geometry.block_from_mass`).

A world model that is unsure how a pushed block moves draws a smear: block colour mixed with the table (or
the goal zone) over a wider area, often with no pixel close enough to the block's colour for the segmentation
to call it the block. The smear is still mostly block-coloured mass. Per frame, each pixel's share of block
colour is its position on the line from its background's colour (the table, or the goal zone inside the zone)
to the block's colour; the block is where that mass is: its rigid mask (from the plan frame where the
segmentation saw it whole) moved to the mass centroid. A frame whose mass is below `block_min_mass_frac` of
the block's area has lost the block.

Colours come from the frames and their layers (the block's from its segmented pixels, the table's from the
background's), so nothing here names a palette. Frames are K,T,H,W,3 uint8; masks H,W bool.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.verifier.contact import centroid


@dataclass(frozen=True)
class BlockModel:
    mask: np.ndarray        # H,W bool: the block as the segmentation saw it whole (the reference frame)
    rgb: np.ndarray         # 3 float: its colour
    centre: tuple[float, float]


def reference_block(frames: np.ndarray, targets: list[np.ndarray], min_px: int = 4) -> BlockModel | None:
    """frames: T,H,W,3; targets: T masks -> the block in the first frame that shows it (the plan's first steps are
    the world model's sharpest; a later mask may be block and smear together), or None."""
    first = next((t for t, m in enumerate(targets) if m.sum() >= min_px), None)
    if first is None:
        return None
    t = first
    mask = targets[t]
    core = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    pixels = frames[t][core if core.sum() >= 4 else mask].astype(np.float32)
    return BlockModel(mask=mask, rgb=np.median(pixels, 0), centre=centroid(mask))


MIX_TOLERANCE = 40.0   # RGB units: a pixel farther than this from the background-to-block segment is no mix of them


def block_share(frame: np.ndarray, background: np.ndarray, block_rgb: np.ndarray,
                tolerance: float = MIX_TOLERANCE) -> np.ndarray:
    """frame: H,W,3 uint8, background: H,W,3 float (each pixel's colour without the block) -> H,W float in [0, 1]:
    the pixel's position on the segment from its background's colour to the block's (0 where the pixel is farther
    than `tolerance` from that segment: some other colour, e.g. the pusher's)."""
    span = block_rgb[None, None] - background
    length = np.maximum((span * span).sum(-1), 1.0)
    offset = frame.astype(np.float32) - background
    share = np.clip((offset * span).sum(-1) / length, 0.0, 1.0)
    residual = np.linalg.norm(offset - share[..., None] * span, axis=-1)
    return np.where(residual <= tolerance, share, 0.0)


def mass_masks(frames: np.ndarray, targets: list[np.ndarray], background: np.ndarray, excluded: list[np.ndarray],
               floor: float, min_mass_frac: float, whole_frac: float) -> list[np.ndarray]:
    """-> T masks of the block: the segmentation's own where it is whole (>= whole_frac of the reference area),
    else the reference mask moved to the block-colour mass centroid (empty where the mass is too small).
    background: T,H,W,3 float; excluded: T masks whose pixels are not the block (the robot, reinserted objects)."""
    ref = reference_block(frames, targets)
    if ref is None:
        return targets
    area = float(ref.mask.sum())
    out = []
    for t, target in enumerate(targets):
        if target.sum() >= whole_frac * area:
            out.append(target)
            continue
        share = block_share(frames[t], background[t], ref.rgb)
        share[excluded[t]] = 0.0
        share = np.where(share >= floor, share, 0.0)
        mass = float(share.sum())
        if mass < min_mass_frac * area:
            out.append(np.zeros_like(target))
            continue
        ys, xs = np.mgrid[: share.shape[0], : share.shape[1]]
        cx, cy = float((share * xs).sum() / mass), float((share * ys).sum() / mass)
        moved = cv2.warpAffine(ref.mask.astype(np.uint8), np.float32([[1, 0, cx - ref.centre[0]], [0, 1, cy - ref.centre[1]]]),
                               ref.mask.shape[::-1], flags=cv2.INTER_NEAREST, borderValue=0)
        out.append(moved.astype(bool))
    return out
