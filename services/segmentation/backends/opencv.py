"""Embedded segmentation: a table-surface model, colour prototypes and connected components.

Per frame:
  1. table region (`table_region`): floor and wall colours count as background only outside it (a
     dim steel-blue spoon on the table is not the wall), board, pan, stove and spoon only inside it
     (the orange-and-wall colour mix at the robot arm's edge is not cutting board).
  2. every pixel gets its nearest known class through `ColourModel` (lookup tables), or UNKNOWN when
     no prototype explains its colour within `MAX_DISTANCE`.
  3. known classes merge into their instance (pepper + stem = pepper); each known instance is one
     mask of its main components (`_main_parts`: one robot, one pan, ... per scene).
  4. a small known-colour patch mostly surrounded by UNKNOWN pixels is part of that novel object
     (the shaded side of a purple pot can be as dark as the robot's slate-blue gripper).
  5. UNKNOWN pixels are opened (removes the 1-px colour-mix rims of anti-aliased or blurred edges),
     closed (joins striped or checkered objects), and every component of at least `MIN_OBJECT_AREA`
     px is one `object` instance: a novel object on or above the table. The edge pixels the opening
     removed join the instance next to them.
Instances are numbered 1..n by label (shared.constants.LABELS order), then by decreasing area.
"""

from __future__ import annotations

import cv2
import numpy as np

from shared.constants import LABELS
from shared.contracts import Instance

from services.segmentation.backends.base import SegmentationBackend
from services.segmentation.backends.colour_model import UNKNOWN, ColourModel, Prototypes

MAX_DISTANCE = 34.0       # shade-normalised RGB distance within which a pixel is a known class
MIN_KNOWN_AREA = 3        # px: smaller components of a known class are dropped (noise)
FRAGMENT_FRACTION = 0.25  # a known instance keeps components of at least this fraction of its largest
ABSORB_MAX_AREA = 20      # px: a smaller known-colour patch mostly surrounded by unknown colour ...
ABSORB_RING_FRACTION = 0.5  # ... (this fraction of its 1-px ring) is part of that novel object
MIN_OBJECT_AREA = 8       # px: smaller unknown-colour components are not objects
TABLE_CLOSE_PX = 5        # closing kernel of the table mask before its hull
OBJECT_NAME = "object"

_SQUARE3 = np.ones((3, 3), np.uint8)
_CROSS3 = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


class OpenCVSegmentation(SegmentationBackend):
    name = "opencv"

    def __init__(self, prototypes: Prototypes | None = None, max_distance: float = MAX_DISTANCE):
        self.prototypes = prototypes or Prototypes.load()
        self.colours = ColourModel(self.prototypes, max_distance)
        self.max_distance = max_distance
        classes = self.prototypes.classes
        self._table_class = next(i for i, p in enumerate(classes) if p.name == "table")
        self._room_classes = [i for i, p in enumerate(classes) if p.where == "off_table"]   # floor, wall
        self._names = self.prototypes.instance_names
        # class index -> group: 0 background, 1..K known instance (names order), K+1 unknown
        self._group_of_class = np.zeros(256, np.uint8)
        for i, proto in enumerate(classes):
            if proto.instance is not None:
                self._group_of_class[i] = 1 + self._names.index(proto.instance)
        self._unknown_group = len(self._names) + 1
        self._group_of_class[UNKNOWN] = self._unknown_group
        self._table_kernel = np.ones((TABLE_CLOSE_PX, TABLE_CLOSE_PX), np.uint8)

    @property
    def model(self) -> str:
        return f"colour-prototypes({len(self.prototypes.classes)} classes, max_distance={self.max_distance:g})"

    # --- per batch -------------------------------------------------------------------------------
    def segment(self, images: np.ndarray, prompts: list[str] | None = None) -> tuple[np.ndarray, list[list[Instance]]]:
        index = ColourModel.index(images)                                           # N,H,W
        on_table = np.stack([self.table_region(i) for i in index])                  # N,H,W
        classes, distance = self.colours.classify(index, on_table)
        groups = self._group_of_class[classes]                                      # N,H,W
        id_maps = np.zeros(images.shape[:3], np.int32)
        instances = [self._segment_one(g, d, out) for g, d, out in zip(groups, distance, id_maps)]
        return id_maps, instances

    def table_region(self, index: np.ndarray) -> np.ndarray:
        """index: H,W colour-table index -> H,W bool: the table top and what stands on it.

        The convex hull of the largest table-coloured blob (shadows included), less the floor- or
        wall-coloured pixels connected to the outside of the hull (the wall beside the far corners).
        An object straddling the table's outline stays inside.
        """
        nearest = self.colours.any_class[index]
        tableish = (nearest == self._table_class).astype(np.uint8)
        mask = cv2.morphologyEx(tableish, cv2.MORPH_CLOSE, self._table_kernel)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        hull = np.zeros(mask.shape, np.uint8)
        if count > 1:
            largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            cv2.fillConvexPoly(hull, cv2.convexHull(cv2.findNonZero((labels == largest).astype(np.uint8))), 1)
        free = np.pad(((hull == 0) | np.isin(nearest, self._room_classes)).astype(np.uint8), 1, constant_values=1)
        flood = np.zeros((free.shape[0] + 2, free.shape[1] + 2), np.uint8)
        cv2.floodFill(free, flood, (0, 0), 2)                                # 2 = reachable from outside
        return free[1:-1, 1:-1] != 2

    # --- per frame -------------------------------------------------------------------------------
    def _segment_one(self, groups: np.ndarray, distance: np.ndarray, id_map: np.ndarray) -> list[Instance]:
        """groups, distance: H,W uint8; fills id_map (H,W int32) in place."""
        found: list[tuple[str, str, np.ndarray, float]] = []           # label, name, mask, score
        groups = _absorb_fragments(groups, self._unknown_group)
        taken = np.zeros(groups.shape, bool)
        for k, name in enumerate(self._names):
            mask = _main_parts(groups == k + 1, MIN_KNOWN_AREA, keep_all=name == "robot")
            if mask.any():
                score = float(np.clip(1.0 - distance[mask].mean() / self.max_distance, 0.0, 1.0))
                found.append((self.prototypes.instance_labels[name], name, mask, 0.5 + 0.5 * score))
                taken |= mask
        raw_unknown = (groups == self._unknown_group).astype(np.uint8)
        unknown = cv2.morphologyEx(cv2.morphologyEx(raw_unknown, cv2.MORPH_OPEN, _CROSS3), cv2.MORPH_CLOSE, _SQUARE3)
        unknown[taken] = 0
        count, labels, stats, _ = cv2.connectedComponentsWithStats(unknown, connectivity=8)
        for c in range(1, count):
            if stats[c, cv2.CC_STAT_AREA] >= MIN_OBJECT_AREA:
                mask = labels == c
                excess = distance[mask].mean() / self.max_distance - 1.0     # how far beyond any known colour
                found.append(("object", OBJECT_NAME, mask, 0.5 + 0.5 * float(np.clip(excess, 0.0, 1.0))))
        found.sort(key=lambda f: (LABELS.index(f[0]), -int(f[2].sum())))
        for i, (_, _, mask, _) in enumerate(found, start=1):
            id_map[mask] = i
        rims = (raw_unknown > 0) & (id_map == 0)          # mixed-colour edge pixels the opening removed
        id_map[rims] = cv2.dilate(id_map.astype(np.float32), _SQUARE3)[rims].astype(np.int32)
        instances = []
        for i, (label, name, _, score) in enumerate(found, start=1):
            mask = id_map == i
            x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
            instances.append(Instance(id=i, label=label, name=name, score=round(score, 4),
                                      bbox=[x, y, x + w, y + h], area=int(mask.sum())))
        return instances


def _main_parts(mask: np.ndarray, min_area: int, keep_all: bool = False) -> np.ndarray:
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


def _absorb_fragments(groups: np.ndarray, unknown_group: int) -> np.ndarray:
    """groups: H,W uint8 -> a copy where known-colour patches (4-connected, of any known classes) of
    < ABSORB_MAX_AREA px whose 1-px ring is mostly `unknown_group` become `unknown_group`."""
    known = ((groups > 0) & (groups != unknown_group)).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(known, connectivity=4)
    out = groups.copy()
    height, width = groups.shape
    for c in range(1, count):
        x, y, w, h, area = stats[c]
        if area >= ABSORB_MAX_AREA:
            continue
        x0, y0, x1, y1 = max(x - 1, 0), max(y - 1, 0), min(x + w + 1, width), min(y + h + 1, height)
        part = labels[y0:y1, x0:x1] == c
        ring = cv2.dilate(part.astype(np.uint8), _SQUARE3).astype(bool) & ~part
        if ring.any() and (groups[y0:y1, x0:x1][ring] == unknown_group).mean() > ABSORB_RING_FRACTION:
            out[y0:y1, x0:x1][part] = unknown_group
    return out
