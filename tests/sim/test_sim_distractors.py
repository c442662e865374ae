"""Distractor files: the shipped ones, malformed ones, and any file in the format."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.distractor_spec import ALT_FILE, DEFAULT_FILE, HOLDOUT_FILE, DistractorFileError, load_distractors
from sim.palette import PALETTE
from sim.sampling import CORRIDOR_X, sample_scene
from sim.scene import FIRST_DISTRACTOR_ID
from sim.simulator import Simulator

GOOD = {"name": "bin", "shape": "cylinder", "size": [[0.1, 0.12], [0.1, 0.12]], "height": [0.1, 0.12],
        "colors": [[255, 0, 255]], "pattern": "solid"}


def _write(tmp_path, entries):
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"distractors": entries}))
    return path


def test_shipped_files_load():
    assert [s.name for s in load_distractors(DEFAULT_FILE)] == ["cardboard_box", "kettle", "pressure_pot"]
    assert {s.shape for s in load_distractors(ALT_FILE)} == {"polygon", "box", "ellipsoid"}


@pytest.mark.parametrize("broken, field", [
    ({"height": None}, "height"),
    ({"shape": "torus"}, "shape"),
    ({"colors": [[300, 0, 0]]}, "colors"),
    ({"shape": "polygon", "size": None}, "vertices"),
    ({"pattern": "stripes"}, "pattern_colors"),
    ({"size": [[0.2, 0.1], [0.1, 0.1]]}, "size"),
])
def test_malformed_entry_names_index_name_and_field(tmp_path, broken, field):
    bad = {k: v for k, v in {**GOOD, **broken, "name": "broken_one"}.items() if v is not None}
    path = _write(tmp_path, [GOOD, bad])
    with pytest.raises(DistractorFileError) as err:
        load_distractors(path)
    message = str(err.value)
    assert "#1" in message and "broken_one" in message and field in message


def test_not_json_and_wrong_top_level(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("{nope")
    with pytest.raises(DistractorFileError, match="JSON"):
        load_distractors(path)
    path.write_text(json.dumps([GOOD]))
    with pytest.raises(DistractorFileError, match="distractors"):
        load_distractors(path)


def test_any_file_in_the_format_places_and_renders(tmp_path):
    prism = {"name": "wedge", "shape": "polygon", "vertices": [[0, 0.06], [0.05, -0.04], [-0.05, -0.04]],
             "height": [0.1, 0.15], "colors": [[255, 255, 0]], "pattern": "checker", "pattern_colors": [[0, 0, 255]]}
    specs = load_distractors(_write(tmp_path, [GOOD, prism]))
    for seed in range(5):
        scene = sample_scene(np.random.default_rng(seed), specs)
        assert 1 <= len(scene.distractors) <= 3
        assert CORRIDOR_X[0] <= scene.distractors[0].center[0] <= CORRIDOR_X[1]
        obs = Simulator(scene).reset()
        assert (obs.instances >= FIRST_DISTRACTOR_ID).sum() > 0


def test_same_seed_same_scene_with_and_without_distractors():
    plain = sample_scene(np.random.default_rng(3))
    cluttered = sample_scene(np.random.default_rng(3), load_distractors(DEFAULT_FILE))
    assert plain.layout == cluttered.layout and plain.spoon == cluttered.spoon and not plain.distractors


def test_shipped_distractor_colours_are_novel():
    palette = np.array(list(PALETTE.values()), dtype=float)
    for path in (DEFAULT_FILE, ALT_FILE, HOLDOUT_FILE):
        for spec in load_distractors(path):
            for color in spec.colors:
                assert np.min(np.linalg.norm(palette - np.asarray(color, float), axis=1)) > 40, spec.name
