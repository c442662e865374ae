"""Novel-distractor files: `{"distractors": [DistractorSpec, ...]}` (sizes in metres).

    {"name": "cardboard_box", "shape": "box", "size": [[0.10, 0.18], [0.08, 0.14]],
     "height": [0.08, 0.16], "colors": [[190, 150, 96]], "pattern": "solid"}

shape: box | cylinder | ellipsoid | polygon. size: a [min, max] range per footprint axis (local x,
y; a cylinder uses the first as its diameter). polygon also needs "vertices": [[x, y], ...] around
its centre (metres; scaled to the sampled size when size is given). pattern: solid | stripes |
checker; stripes and checker alternate with "pattern_colors".
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from sim.scene import Distractor

DISTRACTOR_DIR = Path(__file__).parent / "distractors"
DEFAULT_FILE = DISTRACTOR_DIR / "default.json"
ALT_FILE = DISTRACTOR_DIR / "alt.json"
HOLDOUT_FILE = DISTRACTOR_DIR / "holdout.json"  # never used to choose a threshold or a checkpoint

Range = tuple[float, float]
Channel = Annotated[int, Field(ge=0, le=255)]
Color = tuple[Channel, Channel, Channel]


class DistractorFileError(ValueError):
    """A distractor file that cannot be used; the message names the entry and the field."""


def _check_range(r: Range, what: str) -> None:
    if not (0 < r[0] <= r[1]):
        raise ValueError(f"{what} range must satisfy 0 < min <= max, got {list(r)}")


class DistractorSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1)
    shape: Literal["box", "cylinder", "ellipsoid", "polygon"]
    size: list[Range] | None = Field(default=None, min_length=2, max_length=2)
    height: Range
    colors: list[Color] = Field(min_length=1)
    pattern: Literal["solid", "stripes", "checker"] = "solid"
    pattern_colors: list[Color] | None = None
    vertices: list[tuple[float, float]] | None = None

    @field_validator("size")
    @classmethod
    def _sizes(cls, v: list[Range] | None) -> list[Range] | None:
        for r in v or []:
            _check_range(r, "size")
        return v

    @field_validator("height")
    @classmethod
    def _height(cls, v: Range) -> Range:
        _check_range(v, "height")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> "DistractorSpec":
        if self.size is None and self.shape != "polygon":
            raise ValueError("size: required for shape " + self.shape)
        if self.shape == "polygon" and (not self.vertices or len(self.vertices) < 3):
            raise ValueError("vertices: a polygon needs at least 3 [x, y] vertices")
        if self.shape != "polygon" and self.vertices:
            raise ValueError("vertices: only a polygon takes vertices")
        if self.pattern != "solid" and not self.pattern_colors:
            raise ValueError(f"pattern_colors: pattern {self.pattern!r} needs at least one pattern colour")
        return self

    def sample(self, rng: np.random.Generator, center: tuple[float, float], yaw: float) -> Distractor:
        """Draw a concrete distractor (size, height, colours) standing at `center` with `yaw`."""
        height = float(rng.uniform(*self.height))
        color = tuple(int(v) for v in self.colors[rng.integers(len(self.colors))])
        pcolor = None
        if self.pattern_colors:
            pcolor = tuple(int(v) for v in self.pattern_colors[rng.integers(len(self.pattern_colors))])
        vertices = None
        if self.size is not None:
            footprint = (float(rng.uniform(*self.size[0])), float(rng.uniform(*self.size[1])))
            if self.shape == "cylinder":
                footprint = (footprint[0], footprint[0])
        if self.shape == "polygon":
            v = np.asarray(self.vertices, dtype=np.float64)
            extent = v.max(0) - v.min(0)
            if self.size is not None:
                v = v * (np.asarray(footprint) / np.maximum(extent, 1e-6))
            footprint = tuple(float(e) for e in (v.max(0) - v.min(0)))
            vertices = [tuple(map(float, p)) for p in v]
        return Distractor(name=self.name, shape=self.shape, center=center, footprint=footprint, height=height,
                          yaw=yaw, color=color, pattern=self.pattern, pattern_color=pcolor, vertices=vertices)

    def max_radius(self) -> float:
        """Upper bound of the footprint's bounding radius (for placement)."""
        if self.shape == "polygon":
            v = np.asarray(self.vertices, dtype=np.float64)
            if self.size is not None:
                v = v * (np.array([r[1] for r in self.size]) / np.maximum(v.max(0) - v.min(0), 1e-6))
            return float(np.max(np.linalg.norm(v, axis=1)))
        return float(np.hypot(self.size[0][1], self.size[1][1] if self.shape != "cylinder" else self.size[0][1]) / 2)


def _describe(err: ValidationError) -> str:
    parts = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "(entry)"
        parts.append(f"field '{loc}': {e['msg']}")
    return "; ".join(parts)


def parse_distractors(data: object, source: str = "<data>") -> list[DistractorSpec]:
    if not isinstance(data, dict) or set(data) != {"distractors"} or not isinstance(data["distractors"], list):
        raise DistractorFileError(f"{source}: expected an object {{\"distractors\": [...]}} and nothing else")
    specs = []
    for index, entry in enumerate(data["distractors"]):
        name = entry.get("name", "?") if isinstance(entry, dict) else "?"
        try:
            specs.append(DistractorSpec.model_validate(entry))
        except ValidationError as err:
            raise DistractorFileError(f"{source}: distractor #{index} ({name!r}): {_describe(err)}") from None
    if not specs:
        raise DistractorFileError(f"{source}: the distractor list is empty")
    return specs


def load_distractors(path: str | Path) -> list[DistractorSpec]:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise DistractorFileError(f"{path}: not valid JSON ({err})") from None
    return parse_distractors(data, str(path))
