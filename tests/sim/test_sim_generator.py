"""The procedural distractor generator: deterministic per seed, covering shapes, sizes and the colour space."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from reoi.cli import app
from sim.distractor_spec import load_distractors
from sim.generator import CALIBRATION_SEEDS, NEAR_RGB, generate_distractors, generated_specs, is_report_seed
from sim.palette import PALETTE
from sim.scene import FIRST_DISTRACTOR_ID
from sim.simulator import Simulator

SEEDS = range(40)


def _entries():
    return [e for s in SEEDS for e in generate_distractors(s, 6)["distractors"]]


def test_same_seed_same_file_other_seed_other_file():
    assert generate_distractors(1003, 6) == generate_distractors(1003, 6)
    assert generate_distractors(1003, 6) != generate_distractors(1004, 6)
    # a longer file starts with the shorter one's entries
    assert generate_distractors(5, 8)["distractors"][:3] == generate_distractors(5, 3)["distractors"]


def test_shapes_sizes_and_patterns_all_occur():
    entries = _entries()
    assert {e["shape"] for e in entries} == {"box", "cylinder", "ellipsoid", "polygon"}
    assert {e["pattern"] for e in entries} == {"solid", "stripes", "checker"}
    tall_thin = [e for e in entries if e["height"][0] > 2.5 * e["size"][0][1]]
    assert len(tall_thin) >= 10
    assert any(e["height"][1] < 0.05 for e in entries)                    # flat ones too
    polygons = [e for e in entries if e["shape"] == "polygon"]
    assert {len(p["vertices"]) for p in polygons} >= {3, 4, 5, 6, 7, 8}


def test_colours_cover_the_cube_and_come_near_every_known_class():
    colours = np.array([c for e in _entries() for c in e["colors"] + e.get("pattern_colors", [])], np.float64)
    octants = {tuple(c) for c in (colours >= 128).astype(int)}
    assert len(octants) == 8                                               # the whole RGB cube
    for name, rgb in PALETTE.items():                                      # and close to each known colour
        nearest = np.linalg.norm(colours - np.asarray(rgb), axis=1).min()
        assert nearest <= NEAR_RGB, f"no generated colour within {NEAR_RGB} of {name} {rgb} (nearest {nearest:.1f})"
    near = [e for e in _entries() if "_near_" in e["name"]]
    assert 0.3 < len(near) / len(_entries()) < 0.7


def test_generated_file_places_and_renders():
    specs = generated_specs(1000, 6)
    seen = 0
    for seed in range(6):
        obs = Simulator.from_seed(seed, specs).reset()
        seen += int((obs.instances >= FIRST_DISTRACTOR_ID).any())
    assert seen >= 5


def test_cli_writes_a_loadable_file(tmp_path):
    out = tmp_path / "g.json"
    result = CliRunner().invoke(app, ["sim", "distractors", "--seed", "1001", "--count", "4", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "report set" in result.output
    assert json.loads(out.read_text()) == generate_distractors(1001, 4)
    assert len(load_distractors(out)) == 4


def test_report_seeds_start_at_the_calibration_bound():
    assert not is_report_seed(CALIBRATION_SEEDS - 1) and is_report_seed(CALIBRATION_SEEDS)
