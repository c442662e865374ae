"""Mask operations of the OpenCV segmenter: fragments, contacts, colour splits (H,W bool masks)."""

from __future__ import annotations

import cv2
import numpy as np

FRAGMENT_FRACTION = 0.25  # a known instance keeps components of at least this fraction of its largest
ABSORB_MAX_AREA = 20      # px: a smaller known-colour patch mostly surrounded by unknown colour ...
ABSORB_RING_FRACTION = 0.5  # ... (this fraction of its 1-px ring) is part of that novel object
SPLIT_CHROMA = 0.07       # two touching objects: their mean chromaticities differ by more than this
SPLIT_CONNECTED = 0.8     # ... and each colour is one blob (this much of it in its largest component)
SPLIT_CONTACT = 0.5       # ... and the smaller blob's outline touches the larger one for less than this
BLUR_DISTANCE = 50.0      # colours at least this far from every known one are novel, not a blurred mix
MIN_OBJECT_AREA = 8       # px: smaller unknown-colour components are not objects

SQUARE3 = np.ones((3, 3), np.uint8)    # 8-neighbourhood structuring element


def main_parts(mask: np.ndarray, min_area: int, keep_all: bool = False) -> np.ndarray:
    """mask: H,W bool -> the union of its 8-connected components of at least min_area px and (unless
    keep_all) at least FRAGMENT_FRACTION of the largest: one scene has one pan, so a small far-away
    patch of pan colour is the rim of something else (colours mix at anti-aliased or blurred edges)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    areas = stats[:, cv2.CC_STAT_AREA]
    keep = np.zeros(count, bool)
    if count > 1:
        floor = min_area if keep_all else max(min_area, FRAGMENT_FRACTION * areas[1:].max())
        keep[1:] = areas[1:] >= floor
    return keep[labels]


def row_ends(mask: np.ndarray) -> np.ndarray:
    """mask: H,W bool (not empty) -> N,1,2 int32 (x, y) points: the first and last pixel of each row it has. Their
    convex hull is the mask's (every pixel lies between its row's ends), from two points a row instead of every
    pixel: cv2.convexHull of a table blob's ~2000 pixels took 0.29 ms, of its row ends 0.03 ms, the same vertices."""
    rows = np.flatnonzero(mask.any(1))
    lines = mask[rows]
    first, last = lines.argmax(1), lines.shape[1] - 1 - lines[:, ::-1].argmax(1)
    return np.stack([np.concatenate([first, last]), np.concatenate([rows, rows])], 1).astype(np.int32)[:, None]


def contact(mask: np.ndarray, other: np.ndarray) -> int:
    """Pixels of `other` (H,W bool) in the 1-px ring around `mask` (H,W bool)."""
    return int((cv2.dilate(mask.astype(np.uint8), SQUARE3).astype(bool) & other).sum())


def absorb_fragments(groups: np.ndarray, distance: np.ndarray, unknown_group: int) -> np.ndarray:
    """groups, distance: H,W uint8 -> a copy of groups where known-colour patches (4-connected, of any
    known classes) of < ABSORB_MAX_AREA px whose 1-px ring is mostly novel colour (`unknown_group`
    at least BLUR_DISTANCE from every known colour: not a blurred rim) become `unknown_group`.

    Rings are attributed in one pass: a ring pixel belongs to the largest patch label next to it."""
    known = ((groups > 0) & (groups != unknown_group)).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(known, connectivity=4)
    small = stats[:, cv2.CC_STAT_AREA] < ABSORB_MAX_AREA
    small[0] = False
    if not small.any():
        return groups
    ring_owner = np.where(labels == 0, cv2.dilate(labels.astype(np.float32), SQUARE3).astype(np.int32), 0)
    ring = ring_owner > 0
    ring_size = np.bincount(ring_owner[ring], minlength=count)
    novel = (groups[ring] == unknown_group) & (distance[ring] >= BLUR_DISTANCE)
    ring_unknown = np.bincount(ring_owner[ring], weights=novel, minlength=count)
    absorbed = small & (ring_size > 0) & (ring_unknown > ABSORB_RING_FRACTION * np.maximum(ring_size, 1))
    return np.where(absorbed[labels], np.uint8(unknown_group), groups)


def split_by_colour(image: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    """image: H,W,3 uint8, mask: H,W bool -> [mask], or two masks if the blob is two solid colours."""
    if mask.sum() < 3 * MIN_OBJECT_AREA:
        return [mask]
    x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
    window = (slice(max(y - 1, 0), y + h + 1), slice(max(x - 1, 0), x + w + 1))
    parts = _split_window(image[window], mask[window])
    if len(parts) == 1:
        return [mask]
    out = []
    for part in parts:
        full = np.zeros(mask.shape, bool)
        full[window] = part
        out.append(full)
    return out


def _split_window(image: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    """`_split_by_colour` on a window around the blob."""
    rgb = image[mask].astype(np.float32)
    chroma = rgb / np.maximum(rgb.sum(1, keepdims=True), 1.0)                   # M,3, shading-free
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 10, 1e-3)
    cv2.setRNGSeed(0)
    _, assign, centres = cv2.kmeans(chroma, 2, None, criteria, 1, cv2.KMEANS_PP_CENTERS)
    if np.linalg.norm(centres[0] - centres[1]) < SPLIT_CHROMA:
        return [mask]
    parts = []
    for k in (0, 1):
        part = np.zeros(mask.shape, np.uint8)
        part[mask] = (assign[:, 0] == k)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(part, connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        if count < 2 or areas.max() < max(MIN_OBJECT_AREA, SPLIT_CONNECTED * areas.sum()):
            return [mask]
        parts.append(labels == 1 + int(np.argmax(areas)))
    smaller = min(parts, key=lambda m: m.sum())
    larger = parts[1] if smaller is parts[0] else parts[0]
    outline = smaller & ~cv2.erode(smaller.astype(np.uint8), SQUARE3).astype(bool)
    if contact(larger, outline) > SPLIT_CONTACT * outline.sum():     # a core inside its blurred rim
        return [mask]
    stray = mask & ~(parts[0] | parts[1])                  # small pieces: to the nearer part's colour
    if stray.any():
        near_first = np.linalg.norm(chroma[stray[mask]] - centres[0], axis=1) <= np.linalg.norm(chroma[stray[mask]] - centres[1], axis=1)
        ys, xs = np.nonzero(stray)
        parts[0][ys[near_first], xs[near_first]] = True
        parts[1][ys[~near_first], xs[~near_first]] = True
    return parts
