"""Where a world model's blurred block is (push_to_zone, with `geometry.block_from_mass`).

A world model that is unsure how a pushed block moves draws a smear: block colour mixed with the table (or
the goal zone) over a wider area, often with no pixel close enough to the block's colour for the segmentation
to call it the block. The smear is still mostly block-coloured mass. Per frame, each pixel's share of block
colour is its position on the line from its background's colour (the table, or the goal zone inside the zone)
to the block's colour; the block is where that mass is: its rigid mask (from the plan frame where the
segmentation saw it whole) moved to the mass centroid. A frame whose mass is below `block_min_mass_frac` of
the block's area has lost the block.

A block the world model loses altogether (no mask, too little mass: it fades most of all as it enters the zone)
is held where it was last seen (`block_hold`, `held_block`): a block on a table stays put unless the pusher
moves it, so where the pusher's disk in a lost frame overlaps the held pose, the block is moved on along the
pusher's motion until the disk no longer covers it (a quasi-static push, as the simulator's). For the same reason
a block the pusher does not come near between two frames does not move (`block_touch_px`, `untouched_stays`): the
model sometimes moves a block that a miss or a short push leaves where it is.

A cheap second estimate of where a push leaves the block needs no prediction of the block at all (`pushed_block`):
the block as first seen, pushed along by the predicted pusher alone (a rigid translation, 1-px sub-steps, the
quasi-static push of `held_block`). The world model draws the pusher well (it follows the commanded waypoints) but
sometimes moves a block that a miss passes beside into the zone; the pushed estimate of such a plan stays outside.
push_rule.py weighs it into a safe plan's score (`geometry.w_push_estimate`).

Colours come from the frames and their layers (the block's from its segmented pixels, the table's from the
background's), so nothing here names a palette. Frames are K,T,H,W,3 uint8; masks H,W bool.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.verifier.contact import centroid


def shifted(mask: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """mask: H,W bool moved by (dx, dy) px (nearest pixel; what leaves the frame is dropped)."""
    moved = cv2.warpAffine(mask.astype(np.uint8), np.float32([[1, 0, dx], [0, 1, dy]]), mask.shape[::-1],
                           flags=cv2.INTER_NEAREST, borderValue=0)
    return moved.astype(bool)


def disc(radius: int) -> np.ndarray:
    """The (2r+1)^2 uint8 kernel of the pixels within `radius` (Euclidean) of the centre. A square kernel would call
    two anti-aliased rims that meet only at a corner a contact: on the simulator's own push frames (20 scenes, 160
    plans) the disc keeps every one of the 74 collisions and calls 2 clear plans unsafe, the square 6."""
    yy, xx = np.mgrid[-radius:radius + 1, -radius:radius + 1]
    return (yy * yy + xx * xx <= radius * radius).astype(np.uint8)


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
        out.append(shifted(ref.mask, cx - ref.centre[0], cy - ref.centre[1]))
    return out


def _pushed_clear(block: np.ndarray, pusher: np.ndarray, direction: tuple[float, float], max_px: int) -> np.ndarray:
    """block moved along `direction` (a unit vector, px) by the fewest whole pixels that clear `pusher` (H,W bool);
    unmoved if it does not overlap, or if max_px pixels do not clear it."""
    if not (block & pusher).any():
        return block
    for step in range(1, max_px + 1):
        moved = shifted(block, direction[0] * step, direction[1] * step)
        if not (moved & pusher).any():
            return moved
    return block


def held_block(targets: list[np.ndarray], robots: list[np.ndarray], min_px: int) -> list[np.ndarray]:
    """targets, robots: T masks H,W bool of the block and the pusher -> T block masks where a frame whose block is
    lost (< min_px pixels) gets the last seen one, pushed on by the pusher: where the pusher's mask (grown by 1 px,
    contact) overlaps it, moved along the pusher's centroid motion since the previous frame until they no longer
    overlap. Before the block is first seen nothing is filled in."""
    out: list[np.ndarray] = []
    last = None
    max_px = int(sum(targets[0].shape))
    grow = disc(1)
    for t, mask in enumerate(targets):
        if mask.sum() >= min_px or last is None:
            out.append(mask)
            last = mask if mask.sum() >= min_px else last
            continue
        block = last
        before, now = (centroid(robots[t - 1]) if t else None), centroid(robots[t])
        if before is not None and now is not None:
            dx, dy = now[0] - before[0], now[1] - before[1]
            length = float(np.hypot(dx, dy))
            if length > 0.5:
                pusher = cv2.dilate(robots[t].astype(np.uint8), grow).astype(bool)
                block = _pushed_clear(block, pusher, (dx / length, dy / length), max_px)
        out.append(block)
        last = block
    return out


def untouched_stays(targets: list[np.ndarray], paths: list[np.ndarray | None], min_px: int) -> list[np.ndarray]:
    """targets: T block masks; paths: T masks of where the pusher went from frame t-1 to t, grown by the contact
    tolerance (None where unknown: t = 0, or no pusher in a frame) -> T masks where the block of frame t is the one
    of frame t-1 when the pusher's path does not reach it there (a block on a table moves only when pushed)."""
    out = list(targets)
    for t in range(1, len(out)):
        before = out[t - 1]
        if paths[t] is None or before.sum() < min_px:
            continue
        if not (paths[t] & before).any():
            out[t] = before
    return out


def pushed_block(first: np.ndarray, robots: list[np.ndarray]) -> np.ndarray:
    """first: H,W bool, the block as first seen; robots: T masks of the pusher -> H,W bool: the block pushed by the
    pusher alone. Between frames t-1 and t the pusher's mask of frame t-1 moves along the straight line between the
    two centroids, one pose per pixel of travel; where a pose overlaps the block, the block is moved along that motion
    until they no longer overlap (`_pushed_clear`). Frames without a pusher, and moves under half a pixel, push
    nothing."""
    block = first
    max_px = int(sum(first.shape))
    for before, after in zip(robots[:-1], robots[1:]):
        c0, c1 = centroid(before), centroid(after)
        if c0 is None or c1 is None:
            continue
        dx, dy = c1[0] - c0[0], c1[1] - c0[1]
        length = float(np.hypot(dx, dy))
        if length < 0.5:
            continue
        n = int(np.ceil(length))
        for j in range(1, n + 1):
            block = _pushed_clear(block, shifted(before, dx * j / n, dy * j / n), (dx / length, dy / length), max_px)
    return block
