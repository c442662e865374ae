"""Flagged pieces that are one object: the segmentation splits a striped or shaded distractor into several segments
(and the novelty proposals add the parts it read as background); each would be reported as a distractor of its own.

Two flagged pieces are joined when they touch (within `group_gap_px`) and their union is about as convex as the more
convex of the two (solidity = area / convex-hull area, falling by at most `group_solidity_drop`) and the smaller has
fewer than `group_max_piece_px` pixels: the fragments of one box or can fill each other's hull, while a distractor
beside the spoon or beside another distractor leaves a notch, and two large solid objects side by side (a kettle
beside a box) are two even where their union is convex.
Greedy agglomeration, the pair whose union loses least convexity first, re-judged on the grown groups.

Arrays: id_map H,W int32; masks H,W bool.
"""

from __future__ import annotations

import cv2
import numpy as np


def solidity(mask: np.ndarray) -> float:
    """H,W bool -> its area over the area of its convex hull (1 for a convex blob; 1 for fewer than 3 pixels)."""
    points = np.argwhere(mask)[:, ::-1].astype(np.int32)
    if len(points) < 3:
        return 1.0
    hull = np.zeros(mask.shape, np.uint8)
    cv2.fillConvexPoly(hull, cv2.convexHull(points), 1)
    return float(mask.sum() / max(1, int(hull.sum())))


def group_pieces(masks: list[np.ndarray], gap_px: int, max_drop: float, max_piece_px: int | None = None) -> list[list[int]]:
    """masks: flagged pieces (H,W bool each) -> groups of their indices (each sorted, groups largest first, every
    index in exactly one group) by the rule in the module's doc; with max_piece_px, two groups join only when the
    smaller has fewer pixels than that (two large, solid objects side by side are two objects)."""
    groups = [[i] for i in range(len(masks))]
    union = [m.copy() for m in masks]
    kernel = np.ones((2 * gap_px + 1, 2 * gap_px + 1), np.uint8)
    while len(groups) > 1:
        best = None
        for a in range(len(groups)):
            near = cv2.dilate(union[a].astype(np.uint8), kernel) > 0
            for b in range(a + 1, len(groups)):
                if not (near & union[b]).any():
                    continue
                if max_piece_px is not None and min(int(union[a].sum()), int(union[b].sum())) >= max_piece_px:
                    continue
                drop = max(solidity(union[a]), solidity(union[b])) - solidity(union[a] | union[b])
                if drop <= max_drop and (best is None or drop < best[0]):
                    best = (drop, a, b)
        if best is None:
            break
        _, a, b = best
        groups[a], union[a] = sorted(groups[a] + groups[b]), union[a] | union[b]
        del groups[b], union[b]
    order = sorted(range(len(groups)), key=lambda g: -int(union[g].sum()))
    return [groups[g] for g in order]


def group_flagged(id_map: np.ndarray, ids: list[int], gap_px: int, max_drop: float,
                  max_piece_px: int | None = None) -> list[list[int]]:
    """Flagged ids of id_map -> the groups of 2 or more ids that are one object (largest piece first in each)."""
    masks = [id_map == i for i in ids]
    kept = [i for i, m in zip(ids, masks) if m.any()]
    masks = [m for m in masks if m.any()]
    out = []
    for group in group_pieces(masks, gap_px, max_drop, max_piece_px):
        if len(group) > 1:
            out.append([kept[i] for i in sorted(group, key=lambda i: -int(masks[i].sum()))])
    return out
