"""Specs for the tests: the kitchen spec with edits, written to a temporary file."""

from __future__ import annotations

from pathlib import Path

from shared.spec import spec_path

KITCHEN = spec_path("kitchen").read_text()
# A kitchen camera of another size, and a planar (2-D action) variant of it.
WIDE = (("name: kitchen", "name: wide"), ("height: 64 ", "height: 48 "))
PLANAR = (("name: kitchen", "name: planar"),
          ("    - {name: z, unit: m, low: 0.0, high: 0.5}\n    - {name: gripper, unit: \"1\", low: 0.0, high: 1.0}\n", ""),
          ("  gripper_axis: gripper\n", ""), ("lift_axis: z", "lift_axis: y"), ("home: [0.0, 0.1, 0.36, 0.0]", "home: [0.0, 0.1]"),
          ("names: [x, y, z, closed]", "names: [x, y]"))


def write_spec(folder: Path, edits: tuple, name: str = "edited.yaml") -> Path:
    text = KITCHEN
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    path = Path(folder) / name
    path.write_text(text)
    return path
