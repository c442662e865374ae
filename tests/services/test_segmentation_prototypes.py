"""The segmentation service's colour prototypes are a copy of the simulator's palette (it may not import sim)."""

from __future__ import annotations

import pytest

from services.segmentation.backends.colour_model import Prototypes
from shared.constants import LABELS

palette = pytest.importorskip("sim.palette")


def test_every_palette_colour_is_a_prototype():
    prototypes = {p.name: p for p in Prototypes.load().classes}
    assert set(prototypes) == set(palette.PALETTE)
    for name, rgb in palette.PALETTE.items():
        assert prototypes[name].rgb == tuple(rgb), name


def test_classes_belong_to_the_instances_and_labels_of_the_simulator():
    loaded = Prototypes.load()
    assert loaded.instance_labels == palette.INSTANCE_LABEL
    for proto in loaded.classes:
        expected = palette.CLASS_LABEL[proto.name]
        got = None if proto.instance is None else loaded.instance_labels[proto.instance]
        assert got == expected, proto.name
    assert set(loaded.instance_labels.values()) <= set(LABELS)


def test_where_each_class_may_appear():
    where = {p.name: p.where for p in Prototypes.load().classes}
    assert {n for n, w in where.items() if w == "off_table"} == {"floor", "wall"}
    assert {n for n, w in where.items() if w == "anywhere"} == {"table", "robot_link", "robot_gripper", "pepper", "pepper_stem"}


def test_white_brighter_than_the_lit_table_is_not_table(tmp_path):
    """The table renders at most at 0.96 of its base colour; max_shade 1.03 keeps every rendered table
    pixel (and a slightly bright prediction of one) table, and a white stripe of a novel object not."""
    import json

    import numpy as np

    from services.segmentation.backends.colour_model import PROTOTYPES_FILE, UNKNOWN, ColourModel
    from services.segmentation.backends.opencv import MAX_DISTANCE

    loaded = Prototypes.load()
    table = next(i for i, p in enumerate(loaded.classes) if p.name == "table")
    colours = ColourModel(loaded, MAX_DISTANCE)
    pixels = np.array([[[205, 204, 196], [214, 212, 204], [246, 246, 246]]], np.uint8)  # lit table, bright, white
    cls, _ = colours.classify(ColourModel.index(pixels), np.ones(pixels.shape[:2], bool))
    assert cls[0, 0] == table and cls[0, 1] == table and cls[0, 2] == UNKNOWN
    raw = json.loads(PROTOTYPES_FILE.read_text())
    raw["classes"]["table"]["max_shade"] = 2.0   # beyond shade_range: refused
    (tmp_path / "p.json").write_text(json.dumps(raw))
    with pytest.raises(ValueError, match="max_shade"):
        Prototypes.load(tmp_path / "p.json")


def test_a_dark_grey_blue_object_is_not_the_spoon_in_shadow(tmp_path):
    """The spoon renders at shade >= 0.63 on observations; min_shade 0.55 keeps those pixels spoon, and a dark
    floor-coloured object (shade 0.47 of the spoon's colour) is not spoon (issue 14: it joined the spoon's segment)."""
    import json

    import numpy as np

    from services.segmentation.backends.colour_model import PROTOTYPES_FILE, ColourModel
    from services.segmentation.backends.opencv import MAX_DISTANCE

    pixels = np.array([[[94, 100, 115], [150, 160, 182], [70, 76, 88]]], np.uint8)   # spoon at 0.63, lit; dark object

    def classes(loaded):
        cls, _ = ColourModel(loaded, MAX_DISTANCE).classify(ColourModel.index(pixels), np.ones((1, 3), bool))
        return [loaded.classes[c].name if c < len(loaded.classes) else None for c in cls[0]]

    assert classes(Prototypes.load()) [:2] == ["spoon", "spoon"] and classes(Prototypes.load())[2] != "spoon"
    raw = json.loads(PROTOTYPES_FILE.read_text())
    del raw["classes"]["spoon"]["min_shade"]
    (tmp_path / "p.json").write_text(json.dumps(raw))
    assert classes(Prototypes.load(tmp_path / "p.json"))[2] == "spoon"             # without it: the spoon's
    raw["classes"]["spoon"]["min_shade"] = 1.5                                      # above max: refused
    (tmp_path / "p.json").write_text(json.dumps(raw))
    with pytest.raises(ValueError, match="min_shade"):
        Prototypes.load(tmp_path / "p.json")
