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
