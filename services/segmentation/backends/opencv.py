"""Embedded segmentation: a table-surface model, colour prototypes and connected components.

Per frame:
  1. table region (`table_region`): floor and wall colours count as background only outside it (a
     dim steel-blue spoon on the table is not the wall), board, pan, stove and spoon only inside it
     (the orange-and-wall colour mix at the robot arm's edge is not cutting board).
  2. every pixel gets its nearest known class through `ColourModel` (lookup tables), or UNKNOWN when
     no prototype explains its colour within `MAX_DISTANCE`.
  3. known classes merge into their instance (pepper + stem = pepper); each known instance is one
     mask of its main components (`_main_parts`: one robot, one pan, ... per scene); solid objects'
     masks are eroded first (a 1-2 px line of board colour is the orange-and-table mix at an edge).
  4. a small known-colour patch mostly surrounded by UNKNOWN pixels is part of that novel object
     (the shaded side of a purple pot can be as dark as the robot's slate-blue gripper).
  5. UNKNOWN pixels are opened (removes the 1-px colour-mix rims of anti-aliased or blurred edges),
     closed (joins striped or checkered objects), and every component of at least `MIN_OBJECT_AREA`
     px is one `object` instance: a novel object on or above the table. The edge pixels the opening
     removed join the instance next to them, and so does a near-known-colour blob touching a known
     instance (the smeared rim of a blurred frame).
  6. a watershed on the image grows every instance's confident pixels (and the background's) over
     the uncertain ones, so mixed edge pixels end where the colour edge is.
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
SOLID_INSTANCES = ("cutting_board",)   # seeded from its eroded colour mask (edge mixes look like wood)
MIN_KNOWN_AREA = 3        # px: smaller components of a known class are dropped (noise)
FRAGMENT_FRACTION = 0.25  # a known instance keeps components of at least this fraction of its largest
ABSORB_MAX_AREA = 20      # px: a smaller known-colour patch mostly surrounded by unknown colour ...
ABSORB_RING_FRACTION = 0.5  # ... (this fraction of its 1-px ring) is part of that novel object
SEED_FRACTION = 0.75      # pixels within this fraction of MAX_DISTANCE seed the watershed
BLUR_DISTANCE = 50.0      # unknown blobs nearer than this to a known colour, touching it, are its blur
SPLIT_CHROMA = 0.07       # two touching objects: their mean chromaticities differ by more than this
SPLIT_CONNECTED = 0.8     # ... and each colour is one blob (this much of it in its largest component)
SPLIT_CONTACT = 0.5       # ... and the smaller blob's outline touches the larger one for less than this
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
        instances = [self._segment_one(*one) for one in zip(images, groups, distance, id_maps)]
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

    def _blur_owner(self, mask: np.ndarray, distance: np.ndarray, found: list) -> int | None:
        """The index in `found` of the known instance an unknown component is a blurred part of, or None.

        A blurred edge (or a world-model prediction's smeared object) mixes a known colour with its
        surroundings: near-known colours (median distance < BLUR_DISTANCE) touching a known instance.
        """
        if np.median(distance[mask]) >= BLUR_DISTANCE:
            return None
        contacts = [_contact(mask, known_mask) for _, _, known_mask, _ in found]
        best = int(np.argmax(contacts)) if contacts else -1
        return best if best >= 0 and contacts[best] > 0 else None

    def _watershed(self, image: np.ndarray, groups: np.ndarray, distance: np.ndarray, found: list) -> np.ndarray:
        """-> H,W int32 id map: the confident pixels of each instance (found[i] -> id i+1) and of the
        background seed a watershed on the image; every uncertain pixel (a colour mix at an edge, blur)
        joins the region it is not separated from by a colour edge."""
        confident = distance < SEED_FRACTION * self.max_distance
        markers = np.where((groups == 0) & confident, 1, 0).astype(np.int32)     # 1 = background
        for i, (label, _, mask, _) in enumerate(found):
            markers[mask & (confident | (label == "object"))] = i + 2
        cv2.watershed(np.ascontiguousarray(image), markers)
        edges = markers == -1
        markers[edges] = cv2.dilate(markers.astype(np.float32), _SQUARE3)[edges].astype(np.int32)
        return np.maximum(markers - 1, 0)

    # --- per frame -------------------------------------------------------------------------------
    def _segment_one(self, image: np.ndarray, groups: np.ndarray, distance: np.ndarray, id_map: np.ndarray) -> list[Instance]:
        """image: H,W,3 uint8, groups, distance: H,W uint8; fills id_map (H,W int32) in place."""
        found: list[tuple[str, str, np.ndarray, float]] = []           # label, name, mask, score
        groups = _absorb_fragments(groups, distance, self._unknown_group)
        taken = np.zeros(groups.shape, bool)
        for k, name in enumerate(self._names):
            mask = groups == k + 1
            if not mask.any():
                continue
            if name in SOLID_INSTANCES:                    # a thin patch of their colour is an edge mix
                mask = cv2.erode(mask.astype(np.uint8), _CROSS3).astype(bool)
            mask = _main_parts(mask, MIN_KNOWN_AREA, keep_all=name == "robot")
            if mask.any():
                score = float(np.clip(1.0 - distance[mask].mean() / self.max_distance, 0.0, 1.0))
                found.append((self.prototypes.instance_labels[name], name, mask, 0.5 + 0.5 * score))
                taken |= mask
        raw_unknown = (groups == self._unknown_group).astype(np.uint8)
        unknown = cv2.morphologyEx(cv2.morphologyEx(raw_unknown, cv2.MORPH_OPEN, _CROSS3), cv2.MORPH_CLOSE, _SQUARE3)
        unknown[taken] = 0
        count, labels, stats, _ = cv2.connectedComponentsWithStats(unknown, connectivity=8)
        for c in range(1, count):
            if stats[c, cv2.CC_STAT_AREA] < MIN_OBJECT_AREA:
                continue
            mask = labels == c
            owner = self._blur_owner(mask, distance, found)
            if owner is not None:                                            # a blurred rim, not an object
                label, name, known_mask, score = found[owner]
                found[owner] = (label, name, known_mask | mask, score)
                continue
            for part in _split_by_colour(image, mask):
                excess = distance[part].mean() / self.max_distance - 1.0     # how far beyond any known colour
                found.append(("object", OBJECT_NAME, part, 0.5 + 0.5 * float(np.clip(excess, 0.0, 1.0))))
        found.sort(key=lambda f: (LABELS.index(f[0]), -int(f[2].sum())))
        id_map[:] = self._watershed(image, groups, distance, found)
        instances = []
        for i, (label, name, _, score) in enumerate(found, start=1):
            mask = id_map == i
            x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
            instances.append(Instance.model_construct(   # values valid by construction: skip validation
                id=i, label=label, name=name, score=round(score, 4), bbox=[x, y, x + w, y + h], area=int(mask.sum())))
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


def _contact(mask: np.ndarray, other: np.ndarray) -> int:
    """Pixels of `other` (H,W bool) in the 1-px ring around `mask` (H,W bool)."""
    return int((cv2.dilate(mask.astype(np.uint8), _SQUARE3).astype(bool) & other).sum())


def _absorb_fragments(groups: np.ndarray, distance: np.ndarray, unknown_group: int) -> np.ndarray:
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
    ring_owner = np.where(labels == 0, cv2.dilate(labels.astype(np.float32), _SQUARE3).astype(np.int32), 0)
    ring = ring_owner > 0
    ring_size = np.bincount(ring_owner[ring], minlength=count)
    novel = (groups[ring] == unknown_group) & (distance[ring] >= BLUR_DISTANCE)
    ring_unknown = np.bincount(ring_owner[ring], weights=novel, minlength=count)
    absorbed = small & (ring_size > 0) & (ring_unknown > ABSORB_RING_FRACTION * np.maximum(ring_size, 1))
    return np.where(absorbed[labels], np.uint8(unknown_group), groups)


def _split_by_colour(image: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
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
    outline = smaller & ~cv2.erode(smaller.astype(np.uint8), _SQUARE3).astype(bool)
    if _contact(larger, outline) > SPLIT_CONTACT * outline.sum():     # a core inside its blurred rim
        return [mask]
    stray = mask & ~(parts[0] | parts[1])                  # small pieces: to the nearer part's colour
    if stray.any():
        near_first = np.linalg.norm(chroma[stray[mask]] - centres[0], axis=1) <= np.linalg.norm(chroma[stray[mask]] - centres[1], axis=1)
        ys, xs = np.nonzero(stray)
        parts[0][ys[near_first], xs[near_first]] = True
        parts[1][ys[~near_first], xs[~near_first]] = True
    return parts
