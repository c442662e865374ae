"""Embedded segmentation: a table-surface model, colour prototypes and connected components.

Per frame:
  1. table region: pixels whose nearest prototype is the table (any shade, shadows included), closed,
     plus whatever they enclose. Floor and wall colours count as background only outside it
     (a dark steel-blue spoon on the table is not the wall).
  2. every pixel gets its nearest known class through `ColourModel` (lookup tables), or UNKNOWN when
     no prototype explains its colour within `MAX_DISTANCE`.
  3. known classes merge into their instance (pepper + stem = pepper); each known instance is one
     mask of its main components (`_main_parts`: one robot, one pan, ... per scene).
  4. UNKNOWN pixels are opened (removes the 1-px colour-mix rims of anti-aliased or blurred edges),
     closed (joins striped or checkered objects), and every component of at least `MIN_OBJECT_AREA`
     px is one `object` instance: a novel object on or above the table.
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
        tableish = self.colours.off_table_class[index] == self._table_class          # N,H,W
        on_table = np.stack([self.table_region(t) for t in tableish])
        classes, distance = self.colours.classify(index, on_table)
        groups = self._group_of_class[classes]                                      # N,H,W
        id_maps = np.zeros(images.shape[:3], np.int32)
        instances = [self._segment_one(g, d, out) for g, d, out in zip(groups, distance, id_maps)]
        return id_maps, instances

    def table_region(self, tableish: np.ndarray) -> np.ndarray:
        """tableish: H,W bool -> H,W bool: the closed table mask plus everything it encloses.

        Not a convex hull: the wall beside the table's far corners stays outside, and an object that
        straddles the table's outline is judged against the floor and wall colours too.
        """
        pad = TABLE_CLOSE_PX                          # beyond the image is "not table": closing keeps edge notches
        mask = np.pad(tableish.astype(np.uint8), pad)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._table_kernel)
        outside = 1 - mask                                                   # padded: 1 = not table
        flood = np.zeros((outside.shape[0] + 2, outside.shape[1] + 2), np.uint8)
        cv2.floodFill(outside, flood, (0, 0), 2)                             # 2 = reachable from outside
        return outside[pad:-pad, pad:-pad] != 2

    # --- per frame -------------------------------------------------------------------------------
    def _segment_one(self, groups: np.ndarray, distance: np.ndarray, id_map: np.ndarray) -> list[Instance]:
        """groups, distance: H,W uint8; fills id_map (H,W int32) in place."""
        found: list[tuple[str, str, np.ndarray, float]] = []           # label, name, mask, score
        taken = np.zeros(groups.shape, bool)
        for k, name in enumerate(self._names):
            mask = _main_parts(groups == k + 1, MIN_KNOWN_AREA, keep_all=name == "robot")
            if mask.any():
                score = float(np.clip(1.0 - distance[mask].mean() / self.max_distance, 0.0, 1.0))
                found.append((self.prototypes.instance_labels[name], name, mask, 0.5 + 0.5 * score))
                taken |= mask
        unknown = (groups == self._unknown_group).astype(np.uint8)
        unknown = cv2.morphologyEx(cv2.morphologyEx(unknown, cv2.MORPH_OPEN, _CROSS3), cv2.MORPH_CLOSE, _SQUARE3)
        unknown[taken] = 0
        count, labels, stats, _ = cv2.connectedComponentsWithStats(unknown, connectivity=8)
        for c in range(1, count):
            if stats[c, cv2.CC_STAT_AREA] >= MIN_OBJECT_AREA:
                mask = labels == c
                excess = distance[mask].mean() / self.max_distance - 1.0     # how far beyond any known colour
                found.append(("object", OBJECT_NAME, mask, 0.5 + 0.5 * float(np.clip(excess, 0.0, 1.0))))
        found.sort(key=lambda f: (LABELS.index(f[0]), -int(f[2].sum())))
        instances = []
        for i, (label, name, mask, score) in enumerate(found, start=1):
            id_map[mask] = i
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
