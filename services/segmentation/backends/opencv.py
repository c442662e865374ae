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
     closed (joins striped or checkered objects); patterned objects the opening erased whole come
     back where their unknown pixels are dense (`_patterned`); every component of at least
     `MIN_OBJECT_AREA` px is one `object` instance: a novel object on or above the table. The edge
     pixels the opening removed join the instance next to them, and so does a near-known-colour blob
     touching a known instance (the smeared rim of a blurred frame).
  6. a watershed on the image grows every instance's confident pixels (and the background's) over
     the uncertain ones, so mixed edge pixels end where the colour edge is.
Instances are numbered 1..n by label (shared.constants.LABELS order), then by decreasing area.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from shared.constants import LABELS
from shared.contracts import Instance

from services.segmentation.backends.base import SegmentationBackend
from services.segmentation.backends.colour_model import UNKNOWN, ColourModel, Prototypes
from services.segmentation.backends.mask_ops import (
    BLUR_DISTANCE, MIN_OBJECT_AREA, SQUARE3, absorb_fragments, contact, main_parts, row_ends, split_by_colour,
)

MAX_DISTANCE = 34.0       # shade-normalised RGB distance within which a pixel is a known class
SOLID_INSTANCES = ("cutting_board",)   # seeded from its eroded colour mask (edge mixes look like wood)
MIN_KNOWN_AREA = 3        # px: smaller components of a known class are dropped (noise)
SEED_FRACTION = 0.75      # pixels within this fraction of MAX_DISTANCE seed the watershed
TABLE_CLOSE_PX = 5        # closing kernel of the table mask before its hull
TEXTURE_WINDOW = 5        # px: window of the unknown-colour density ...
TEXTURE_DENSITY = 0.4     # ... at which scattered unknown pixels are a patterned object, kept through the opening
OBJECT_NAME = "object"
MIX_DISTANCE = 16.0       # RGB units: a pixel this close to the segment between two known colours is their mix ...
NO_RIM_LABELS = ("object",)   # known instances that take no blurred rims (issue 14: generator seeds 0-31 x scenes
# 3000-3039, box recall 0.867 -> 0.882, precision 0.851 -> 0.854: a distractor beside the spoon was its "rim")
SEPARATE_LABELS = ("object",)   # known instances whose 8-connected parts are instances of their own (issue 14: a
# distractor of the spoon's colour apart from the spoon was one `spoon` segment with it, one box around both)
MIX_SHARE = 0.85          # ... and a blob with this share of such mixes of a touching instance's colour is its rim

_CROSS3 = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
_KNOWN_MARGIN = np.ones((5, 5), np.uint8)   # dilating known instances by it: pattern pixels must be >= 3 px away


def mix_residual(pixels: np.ndarray, own: np.ndarray, others: np.ndarray) -> np.ndarray:
    """pixels: M,3, own: A,3, others: C,3 float -> M: each pixel's RGB distance to the nearest segment between
    one of `own` and one of `others` (an edge pixel covering both surfaces has a colour on that segment)."""
    best = np.full(len(pixels), np.inf, np.float32)
    for a in own:
        for b in others:
            span = a - b
            length = float(span @ span)
            if length < 1.0:
                continue
            t = np.clip((pixels - b) @ span / length, 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(pixels - (b + t[:, None] * span), axis=1))
    return best


def separate_parts(mask: np.ndarray) -> list[np.ndarray]:
    """mask: H,W bool -> its 8-connected components (H,W bool each), largest first."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    return [labels == c for c in sorted(range(1, count), key=lambda c: -int(stats[c, cv2.CC_STAT_AREA]))]


class OpenCVSegmentation(SegmentationBackend):
    name = "opencv"

    def __init__(self, prototypes: Prototypes | None = None, max_distance: float = MAX_DISTANCE, source: str | None = None):
        self.prototypes = prototypes or Prototypes.load()
        self._source = source
        self.colours = ColourModel(self.prototypes, max_distance)
        self.max_distance = max_distance
        classes = self.prototypes.classes
        self._table_class = next(i for i, p in enumerate(classes) if p.name == "table")
        # class index (uint8) -> whether it is a floor or wall colour: a lookup, not np.isin per frame
        self._room_class = np.isin(np.arange(256), [i for i, p in enumerate(classes) if p.where == "off_table"])
        self._names = self.prototypes.instance_names
        # class index -> group: 0 background, 1..K known instance (names order), K+1 unknown
        self._group_of_class = np.zeros(256, np.uint8)
        for i, proto in enumerate(classes):
            if proto.instance is not None:
                self._group_of_class[i] = 1 + self._names.index(proto.instance)
        self._unknown_group = len(self._names) + 1
        self._group_of_class[UNKNOWN] = self._unknown_group
        self._table_kernel = np.ones((TABLE_CLOSE_PX, TABLE_CLOSE_PX), np.uint8)
        self._class_rgb = np.array([p.rgb for p in classes], np.float32)                      # C,3
        self._instance_rgb = {name: np.array([p.rgb for p in classes if p.instance == name], np.float32)
                              for name in self._names}

    @classmethod
    def from_settings(cls, settings) -> "OpenCVSegmentation":
        """The colour prototypes of `settings.segmentation_prototypes` (a spec's own), else the kitchen's."""
        if settings.segmentation_prototypes is None:
            return cls()
        path = Path(settings.segmentation_prototypes)
        return cls(Prototypes.load(path), source=path.name)

    @property
    def model(self) -> str:
        source = f", {self._source}" if self._source else ""
        return f"colour-prototypes({len(self.prototypes.classes)} classes, max_distance={self.max_distance:g}{source})"

    def spec_mismatches(self, spec) -> list[str]:
        """The spec's labels (all but the catch-all `object` role) must be instances these colour prototypes
        know, with the same role: a block the prototypes have never seen would only ever be an `object`."""
        known = {name.replace("_", " "): label for name, label in self.prototypes.instance_labels.items()}
        out = []
        for label in spec.labels:
            if label.role == "object":
                continue
            role = known.get(label.name.replace("_", " "))
            if role is None:
                out.append(f"label {label.name!r} ({label.role}): the colour prototypes know {sorted(known)}")
            elif role != label.role:
                out.append(f"label {label.name!r}: role {label.role} in the spec, {role} in the colour prototypes")
        return out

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
            cv2.fillConvexPoly(hull, cv2.convexHull(row_ends(labels == largest)), 1)
        free = np.pad(((hull == 0) | self._room_class[nearest]).astype(np.uint8), 1, constant_values=1)
        flood = np.zeros((free.shape[0] + 2, free.shape[1] + 2), np.uint8)
        cv2.floodFill(free, flood, (0, 0), 2)                                # 2 = reachable from outside
        return free[1:-1, 1:-1] != 2

    def _mix_owner(self, image: np.ndarray, mask: np.ndarray, found: list) -> int | None:
        """With the prototypes' `mix_rims` (a flat-lit scene, e.g. the push spec's): the index in `found` of the
        known instance touching an unknown component whose pixels are mostly mixes (within MIX_DISTANCE of the
        segment between two colours) of that instance's colour and another known colour, or None. A world model's
        blurred block is a ring of red-and-table mixes, far from both and from BLUR_DISTANCE's test."""
        if not self.prototypes.mix_rims:
            return None
        pixels = image[mask].astype(np.float32)                                   # M,3
        best, best_share = None, 0.0
        for n, (label, name, known_mask, _) in enumerate(found):
            if label == "object" or not contact(mask, known_mask):
                continue
            share = float((mix_residual(pixels, self._instance_rgb[name], self._class_rgb) < MIX_DISTANCE).mean())
            if share > best_share:
                best, best_share = n, share
        return best if best_share >= MIX_SHARE else None

    def _blur_owner(self, mask: np.ndarray, distance: np.ndarray, found: list) -> int | None:
        """The index in `found` of the known instance an unknown component is a blurred part of, or None.

        A blurred edge (or a world-model prediction's smeared object) mixes a known colour with its
        surroundings: near-known colours (median distance < BLUR_DISTANCE) touching a known instance, unless
        that instance's label is in NO_RIM_LABELS (the spoon: a novel object touching it stays an object of its
        own instead of joining the spoon's segment; either way it is a collider).
        """
        if np.median(distance[mask]) >= BLUR_DISTANCE:
            return None
        contacts = [contact(mask, known_mask) for _, _, known_mask, _ in found]
        best = int(np.argmax(contacts)) if contacts else -1
        if best < 0 or contacts[best] == 0:
            return None
        return None if found[best][0] in NO_RIM_LABELS else best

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
        markers[edges] = cv2.dilate(markers.astype(np.float32), SQUARE3)[edges].astype(np.int32)
        return np.maximum(markers - 1, 0)

    @staticmethod
    def _patterned(raw_unknown: np.ndarray, unknown: np.ndarray, taken: np.ndarray) -> np.ndarray:
        """raw_unknown, unknown (after the opening and closing), taken: H,W -> H,W uint8: `unknown` plus the
        patterned objects the opening erased. A checkered or striped object's colours mix at 64 px, so its
        unknown pixels are scattered among table- and known-coloured ones. Where they are dense
        (TEXTURE_DENSITY of a TEXTURE_WINDOW window) and away from known instances they are kept and closed.
        A patch that would join regions the opening kept is split between them: each pixel goes to the nearest
        kept region of its own blob, and the pixels bordering another region are cut (a 2-px gap, so the
        parts stay apart under 8-connectivity); two neighbouring objects are not joined through the pattern.
        TEXTURE_DENSITY = 0 turns the step off (how the "without" figures in the README were measured)."""
        dense = cv2.blur(raw_unknown.astype(np.float32), (TEXTURE_WINDOW, TEXTURE_WINDOW)) >= TEXTURE_DENSITY
        clear = cv2.dilate(taken.astype(np.uint8), _KNOWN_MARGIN) == 0
        spared = raw_unknown.astype(bool) & dense & clear & (unknown == 0)
        if not spared.any():
            return unknown
        grown = cv2.morphologyEx(unknown | spared.astype(np.uint8), cv2.MORPH_CLOSE, SQUARE3)
        count, component = cv2.connectedComponents(grown, connectivity=8)
        n_kept, kept = cv2.connectedComponents(unknown, connectivity=8)
        component_of = np.zeros(n_kept, np.int32)
        component_of[kept.ravel()] = component.ravel()       # a kept region lies inside one component
        shared = (np.bincount(component_of[1:], minlength=count) >= 2)[component] & (grown > 0)
        if not shared.any():
            return grown
        _, nearest = cv2.distanceTransformWithLabels((kept == 0).astype(np.uint8), cv2.DIST_L2, 3,
                                                     labelType=cv2.DIST_LABEL_PIXEL)
        region_of = np.zeros(int(nearest.max()) + 1, np.int32)
        region_of[nearest[kept > 0]] = kept[kept > 0]
        assigned = region_of[nearest]
        own = shared & (component_of[assigned] == component)   # the nearest region lies in the pixel's own blob
        region = np.where(own, assigned, 0).astype(np.float32)
        high = cv2.dilate(region, SQUARE3)
        low = cv2.erode(np.where(own, region, np.float32(n_kept + 1)), SQUARE3)
        cut = shared & (kept == 0) & (~own | (high != region) | (low != region))
        return ((grown > 0) & ~cut).astype(np.uint8)

    # --- per frame -------------------------------------------------------------------------------
    def _segment_one(self, image: np.ndarray, groups: np.ndarray, distance: np.ndarray, id_map: np.ndarray) -> list[Instance]:
        """image: H,W,3 uint8, groups, distance: H,W uint8; fills id_map (H,W int32) in place."""
        found: list[tuple[str, str, np.ndarray, float]] = []           # label, name, mask, score
        groups = absorb_fragments(groups, distance, self._unknown_group)
        taken = np.zeros(groups.shape, bool)
        for k, name in enumerate(self._names):
            mask = groups == k + 1
            if not mask.any():
                continue
            if name in SOLID_INSTANCES:                    # a thin patch of their colour is an edge mix
                mask = cv2.erode(mask.astype(np.uint8), _CROSS3).astype(bool)
            mask = main_parts(mask, MIN_KNOWN_AREA, keep_all=name == "robot")
            label = self.prototypes.instance_labels[name]
            for part in (separate_parts(mask) if label in SEPARATE_LABELS else [mask] if mask.any() else []):
                score = float(np.clip(1.0 - distance[part].mean() / self.max_distance, 0.0, 1.0))
                found.append((label, name, part, 0.5 + 0.5 * score))
                taken |= part
        raw_unknown = (groups == self._unknown_group).astype(np.uint8)
        unknown = cv2.morphologyEx(cv2.morphologyEx(raw_unknown, cv2.MORPH_OPEN, _CROSS3), cv2.MORPH_CLOSE, SQUARE3)
        if TEXTURE_DENSITY:
            unknown = self._patterned(raw_unknown, unknown, taken)
        unknown[taken] = 0
        count, labels, stats, _ = cv2.connectedComponentsWithStats(unknown, connectivity=8)
        for c in range(1, count):
            if stats[c, cv2.CC_STAT_AREA] < MIN_OBJECT_AREA:
                continue
            mask = labels == c
            owner = self._blur_owner(mask, distance, found)
            if owner is None:
                owner = self._mix_owner(image, mask, found)
            if owner is not None:                                            # a blurred rim, not an object
                label, name, known_mask, score = found[owner]
                found[owner] = (label, name, known_mask | mask, score)
                continue
            for part in split_by_colour(image, mask):
                excess = distance[part].mean() / self.max_distance - 1.0     # how far beyond any known colour
                found.append(("object", OBJECT_NAME, part, 0.5 + 0.5 * float(np.clip(excess, 0.0, 1.0))))
        return self._number(self._watershed(image, groups, distance, found), found, id_map)

    @staticmethod
    def _number(regions: np.ndarray, found: list, id_map: np.ndarray) -> list[Instance]:
        """regions: H,W int32 (found[i] -> i+1) -> instances numbered 1..n by label, then decreasing
        area (instances the watershed left too small are dropped); writes those ids into id_map."""
        areas = np.bincount(regions.ravel(), minlength=len(found) + 1)[1:]
        kept = [i for i, f in enumerate(found) if areas[i] >= (MIN_OBJECT_AREA if f[0] == "object" else MIN_KNOWN_AREA)]
        kept.sort(key=lambda i: (LABELS.index(found[i][0]), -areas[i]))
        new_id = np.zeros(len(found) + 1, np.int32)
        new_id[[i + 1 for i in kept]] = np.arange(1, len(kept) + 1)
        id_map[:] = new_id[regions]
        instances = []
        for number, i in enumerate(kept, start=1):
            label, name, _, score = found[i]
            x, y, w, h = cv2.boundingRect((id_map == number).astype(np.uint8))
            instances.append(Instance.model_construct(   # values valid by construction: skip validation
                id=number, label=label, name=name, score=round(score, 4), bbox=[x, y, x + w, y + h], area=int(areas[i])))
        return instances
