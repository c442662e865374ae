"""Procedural distractor files: `generate_distractors(seed, count)` -> `{"distractors": [...]}`.

What a distractor file nobody here chose looks like, drawn from a seed (the same seed, the same file):
  shape   box | cylinder | ellipsoid | polygon (random star-shaped outline, 3-8 vertices)
  size    one of four kinds: regular, tall and thin, flat and wide, small (see SIZE_KINDS)
  colour  half of the entries: uniform over the whole RGB cube; the other half: near a known class's
          colour (sim.palette.PALETTE, the table and the robot included), NEAR_RGB units or closer
  pattern solid | stripes | checker, the second colour drawn the same way
Names say what was drawn (`g<seed>_<i>_<shape>_<size kind>_<near ...|free>`), so the bench's per-name
figures read without the file. Evaluation protocol (calibrate on seeds < CALIBRATION_SEEDS, report on
the rest): sim/README.md, "Generated distractor files".
"""

from __future__ import annotations

import numpy as np

from sim.distractor_spec import DistractorSpec, parse_distractors
from sim.palette import PALETTE

CALIBRATION_SEEDS = 1000          # generator seeds below this may be tuned on; seeds >= this are report sets
SHAPES = ("box", "cylinder", "ellipsoid", "polygon")
PATTERNS = ("solid", "stripes", "checker")
NEAR_FRACTION = 0.5               # share of colours drawn near a known class's colour
NEAR_RGB = 30.0                   # "near": at most this Euclidean RGB distance from the palette colour
# kind -> ((footprint min, max) metres per axis, (height min, max) metres); widths of a range are drawn inside
SIZE_KINDS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "regular": ((0.07, 0.16), (0.05, 0.16)),
    "tall": ((0.03, 0.06), (0.16, 0.28)),        # tall and thin: a bottle, a pole
    "flat": ((0.12, 0.20), (0.015, 0.04)),       # flat and wide: a tray, a book
    "small": ((0.035, 0.06), (0.03, 0.07)),
}
SIZE_WEIGHTS = (0.4, 0.2, 0.2, 0.2)
RANGE_SPREAD = 0.25               # a spec's [min, max] spans this share of its drawn value


def _colour(rng: np.random.Generator) -> tuple[list[int], str]:
    """-> (RGB, what it is near: a palette name, or 'free')."""
    if rng.random() < NEAR_FRACTION:
        name = sorted(PALETTE)[int(rng.integers(len(PALETTE)))]
        base = np.asarray(PALETTE[name], np.float64)
        direction = rng.normal(size=3)
        direction /= max(np.linalg.norm(direction), 1e-9)
        rgb = np.clip(np.round(base + direction * rng.uniform(0.0, NEAR_RGB)), 0, 255)
        return [int(v) for v in rgb], name
    return [int(v) for v in rng.integers(0, 256, size=3)], "free"


def _range(rng: np.random.Generator, lo_hi: tuple[float, float]) -> list[float]:
    value = float(rng.uniform(*lo_hi))
    return [round(value * (1 - RANGE_SPREAD / 2), 4), round(value * (1 + RANGE_SPREAD / 2), 4)]


def _polygon(rng: np.random.Generator) -> list[list[float]]:
    """A star-shaped outline around the origin: 3-8 vertices at jittered even angles, radii 0.5-1.0 of 5 cm
    (scaled to the entry's size when the simulator samples it), so concave outlines occur too."""
    n = int(rng.integers(3, 9))
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.35, 0.35, size=n) * (2 * np.pi / n)
    radii = rng.uniform(0.5, 1.0, size=n)
    pts = np.stack([np.cos(angles) * radii, np.sin(angles) * radii], 1) * 0.05
    return [[round(float(x), 4), round(float(y), 4)] for x, y in pts]


def _entry(rng: np.random.Generator, seed: int, index: int) -> dict:
    shape = SHAPES[int(rng.integers(len(SHAPES)))]
    kind = list(SIZE_KINDS)[int(rng.choice(len(SIZE_KINDS), p=SIZE_WEIGHTS))]
    footprint, height = SIZE_KINDS[kind]
    colour, near = _colour(rng)
    pattern = PATTERNS[int(rng.integers(len(PATTERNS)))]
    entry: dict = {
        "name": f"g{seed}_{index}_{shape}_{kind}_{'near_' + near if near != 'free' else 'free'}",
        "shape": shape,
        "size": [_range(rng, footprint), _range(rng, footprint)],
        "height": _range(rng, height),
        "colors": [colour],
        "pattern": pattern,
    }
    if pattern != "solid":
        entry["pattern_colors"] = [_colour(rng)[0]]
    if shape == "polygon":
        entry["vertices"] = _polygon(rng)
    return entry


def generate_distractors(seed: int, count: int) -> dict:
    """A distractor file's content (validated by sim.distractor_spec), deterministic in (seed, count)."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng([seed, 14])
    data = {"distractors": [_entry(rng, seed, i) for i in range(count)]}
    parse_distractors(data, f"generator seed {seed}")   # never write a file the simulator would refuse
    return data


def dumps_distractors(data: dict) -> str:
    """A distractor file's text: one entry per line, as the shipped files are written."""
    import json

    return '{"distractors": [\n' + ",\n".join("  " + json.dumps(e) for e in data["distractors"]) + "\n]}\n"


def generated_specs(seed: int, count: int) -> list[DistractorSpec]:
    return parse_distractors(generate_distractors(seed, count), f"generator seed {seed}")


def is_report_seed(seed: int) -> bool:
    """Seeds >= CALIBRATION_SEEDS are report sets: nothing may be tuned on them."""
    return seed >= CALIBRATION_SEEDS
