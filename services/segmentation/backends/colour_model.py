"""Shading-robust colour classification of pixels against the known classes' prototypes.

A surface of base colour p renders as about `p * s` (s = shade, `shade_range` covers light, ambient
and blob shadows), so a pixel x is compared with the ray through p: s* = clamp(x.p / p.p) and the
distance is |x - s* p| in RGB units. Every quantised RGB value's nearest class and distance are
precomputed once into lookup tables, so classifying a batch is two array look-ups.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PROTOTYPES_FILE = Path(__file__).with_name("prototypes.json")
QUANT_SHIFT = 2                 # the tables index RGB >> 2: 64 levels a channel
UNKNOWN = 255                   # class index of a pixel no prototype explains


@dataclass(frozen=True)
class Prototype:
    name: str                   # class, e.g. "pepper_stem"
    rgb: tuple[int, int, int]   # unlit base colour
    instance: str | None        # instance it belongs to, e.g. "pepper"; None = background
    where: str                  # "anywhere" | "off_table" (floor, wall) | "on_table" (board, pan, ...)
    max_shade: float | None = None  # brightest shade this class renders at (None: shade_range's upper end)
    min_shade: float | None = None  # darkest shade this class renders at (None: shade_range's lower end)


@dataclass(frozen=True)
class Prototypes:
    classes: tuple[Prototype, ...]
    instance_labels: dict[str, str]          # instance name -> label (shared.constants.LABELS)
    shade_range: tuple[float, float]
    mix_rims: bool = False                   # an unknown blob of mixes of a touching instance's colour is its rim

    @classmethod
    def load(cls, path: Path = PROTOTYPES_FILE) -> "Prototypes":
        data = json.loads(Path(path).read_text())
        classes = tuple(
            Prototype(name, tuple(c["rgb"]), c["instance"], c["where"], c.get("max_shade"), c.get("min_shade"))
            for name, c in data["classes"].items()
        )
        low, high = data["shade_range"]
        for proto in classes:
            if proto.where not in ("anywhere", "off_table", "on_table"):
                raise ValueError(f"{path}: class {proto.name} has unknown where={proto.where!r}")
            if proto.instance is not None and proto.instance not in data["instances"]:
                raise ValueError(f"{path}: class {proto.name} names unknown instance {proto.instance!r}")
            if proto.max_shade is not None and not low < proto.max_shade <= high:
                raise ValueError(f"{path}: class {proto.name} has max_shade {proto.max_shade} outside ({low}, {high}]")
            if proto.min_shade is not None and not low <= proto.min_shade < (proto.max_shade or high):
                raise ValueError(f"{path}: class {proto.name} has min_shade {proto.min_shade} outside "
                                 f"[{low}, {proto.max_shade or high})")
        return cls(classes, dict(data["instances"]), tuple(data["shade_range"]), bool(data.get("mix_rims", False)))

    @property
    def instance_names(self) -> tuple[str, ...]:
        return tuple(self.instance_labels)


def shaded_distance(pixels: np.ndarray, rgb: tuple[int, int, int], shade_range: tuple[float, float]) -> np.ndarray:
    """pixels: M,3 float -> M float: distance from each pixel to the nearest shade of `rgb`."""
    base = np.asarray(rgb, np.float32)
    shade = np.clip(pixels @ base / float(base @ base), *shade_range)
    return np.linalg.norm(pixels - shade[:, None] * base, axis=1) / np.clip(shade, 0.5, 1.0)


class ColourModel:
    """Lookup tables over quantised RGB: nearest class (index into `prototypes.classes`) and distance.

    `any_class` over all classes; for classifying, `on_table` (without the "off_table" classes) and
    `off_table` (without the "on_table" ones).
    """

    def __init__(self, prototypes: Prototypes, max_distance: float):
        self.prototypes = prototypes
        self.max_distance = max_distance
        levels = 256 >> QUANT_SHIFT
        axis = (np.arange(levels, dtype=np.float32) + 0.5) * (1 << QUANT_SHIFT)
        grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)   # L^3,3
        low, high = prototypes.shade_range
        dist = np.stack([shaded_distance(grid, p.rgb, (p.min_shade or low, p.max_shade or high))
                         for p in prototypes.classes], 1)
        self.any_class, _ = self._tables(dist)
        self.on_table_class, self.on_table_dist = self._tables(self._without(dist, "off_table"))
        self.off_table_class, self.off_table_dist = self._tables(self._without(dist, "on_table"))

    def _without(self, dist: np.ndarray, where: str) -> np.ndarray:
        out = dist.copy()
        out[:, [i for i, p in enumerate(self.prototypes.classes) if p.where == where]] = np.inf
        return out

    def _tables(self, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nearest = dist.argmin(1)
        best = dist[np.arange(len(dist)), nearest]
        cls = np.where(best <= self.max_distance, nearest, UNKNOWN).astype(np.uint8)
        return cls, np.minimum(best, 255).astype(np.uint8)

    @staticmethod
    def index(images: np.ndarray) -> np.ndarray:
        """images: ...,3 uint8 -> ... int32 table index."""
        q = (images >> QUANT_SHIFT).astype(np.int32)
        bits = 8 - QUANT_SHIFT
        return (q[..., 0] << (2 * bits)) | (q[..., 1] << bits) | q[..., 2]

    def classify(self, index: np.ndarray, on_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """index: ... int32 (from `index`), on_table: ... bool -> class: ... uint8, distance: ... uint8."""
        cls = np.where(on_table, self.on_table_class[index], self.off_table_class[index])
        dist = np.where(on_table, self.on_table_dist[index], self.off_table_dist[index])
        return cls, dist
