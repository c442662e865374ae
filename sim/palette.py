"""Colours of every known (in-distribution) class, and the label each class carries.

One place defines them: the renderer draws with these, and a colour-prototype segmenter can be
built from them. The shipped distractor files (sim/distractors/*.json) use colours far from all of these;
generated ones (sim/generator.py) may come as close as real objects do.

The rendered colour of a surface is `PALETTE[name] * shade`, shade in about [0.55, 1.05]
(Lambertian light + ambient), so prototypes should compare chromaticity rather than raw RGB.
"""

from __future__ import annotations

RGB = tuple[int, int, int]

# name -> RGB (uint8) of the unlit base colour.
PALETTE: dict[str, RGB] = {
    "floor": (62, 66, 76),            # dark blue-grey floor below/behind the table
    "wall": (88, 92, 104),            # back wall behind the robot
    "table": (214, 212, 204),         # light-grey table top
    "robot_link": (236, 122, 30),     # orange arm links and base
    "robot_gripper": (58, 68, 104),   # dark slate-blue gripper palm and fingers
    "pepper": (40, 168, 52),          # green pepper (the target)
    "pepper_stem": (28, 96, 30),      # its darker stem
    "cutting_board": (150, 84, 48),   # reddish wood
    "pan": (34, 34, 36),              # black pan outside wall and handle
    "pan_inside": (58, 58, 62),       # its lighter inside floor and wall
    "stove": (112, 28, 28),           # dark-red stove body
    "burner": (22, 20, 20),           # black burner ring on the stove
    "spoon": (150, 160, 182),         # steel-blue silver spoon (in-distribution clutter)
}

# Which instance label (shared.constants.LABELS) each class belongs to; None = background.
CLASS_LABEL: dict[str, str | None] = {
    "floor": None,
    "wall": None,
    "table": None,
    "robot_link": "robot",
    "robot_gripper": "robot",
    "pepper": "target",
    "pepper_stem": "target",
    "cutting_board": "support",
    "pan": "goal",
    "pan_inside": "goal",
    "stove": "support",
    "burner": "support",
    "spoon": "object",
}

# Instance names the simulator emits (Observation.instances ids map to these).
INSTANCE_LABEL: dict[str, str] = {
    "robot": "robot",
    "pepper": "target",
    "pan": "goal",
    "cutting_board": "support",
    "stove": "support",
    "spoon": "object",
}
DISTRACTOR_LABEL = "object"
