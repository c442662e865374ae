"""Scene description (plain dataclasses, constructible by hand in tests) and its solid entities.

A `Scene` is the task layout the policy may know (`TaskLayout`), plus clutter (the spoon) and the
novel distractors, which a policy may NOT use. `scene_entities` turns it into instances made of
primitives: the same primitives are drawn by the renderer and used as collision volumes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.palette import DISTRACTOR_LABEL, INSTANCE_LABEL, PALETTE
from sim.primitives import Box, Cup, Cylinder, Ellipsoid, Primitive, Prism

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]

ROBOT_ID, PEPPER_ID, PAN_ID, BOARD_ID, STOVE_ID, SPOON_ID = 1, 2, 3, 4, 5, 6
FIRST_DISTRACTOR_ID = 7

PEPPER_RADII: Vec3 = (0.048, 0.044, 0.042)
STEM_RADIUS, STEM_HEIGHT = 0.009, 0.02


@dataclass
class Board:
    center: Vec2
    half: Vec2 = (0.12, 0.085)
    thickness: float = 0.022
    yaw: float = 0.0

    @property
    def top(self) -> float:
        return self.thickness


@dataclass
class Stove:
    center: Vec2
    half: Vec2 = (0.125, 0.125)
    height: float = 0.06


@dataclass
class Pan:
    center: Vec2
    base_z: float                     # bottom of the pan (the stove top)
    handle_yaw: float = 0.0           # direction the handle points, radians from +x
    radius: float = 0.105
    inner_radius: float = 0.094
    height: float = 0.058
    floor: float = 0.010
    handle_length: float = 0.13

    @property
    def floor_z(self) -> float:
        return self.base_z + self.floor

    @property
    def rim_z(self) -> float:
        return self.base_z + self.height


@dataclass
class TaskLayout:
    """What a policy may know: where the pepper, board, pan and stove are."""

    pepper: Vec3                      # pepper centre at the start
    board: Board
    stove: Stove
    pan: Pan


@dataclass
class Spoon:
    center: Vec2
    yaw: float = 0.0
    length: float = 0.2


@dataclass
class Distractor:
    """A novel object placed on the table (a sample of a sim.distractor_spec.DistractorSpec)."""

    name: str
    shape: str                         # box | cylinder | ellipsoid | polygon
    center: Vec2
    footprint: Vec2                    # full extent along local x, y (metres)
    height: float
    yaw: float = 0.0
    color: tuple[int, int, int] = (255, 0, 255)
    pattern: str = "solid"
    pattern_color: tuple[int, int, int] | None = None
    vertices: list[Vec2] | None = None  # polygon only, local metres

    @property
    def footprint_radius(self) -> float:
        if self.shape == "polygon" and self.vertices:
            return float(np.max(np.linalg.norm(np.asarray(self.vertices), axis=1)))
        return float(np.hypot(*self.footprint) / 2)


@dataclass
class Scene:
    layout: TaskLayout
    spoon: Spoon | None = None
    distractors: list[Distractor] = field(default_factory=list)
    gripper_start: Vec3 = (0.0, 0.1, 0.36)
    seed: int | None = None


@dataclass
class Entity:
    id: int
    name: str
    label: str
    primitives: list[Primitive]


def pepper_primitives(center: np.ndarray) -> list[Primitive]:
    c = np.asarray(center, dtype=np.float64)
    body = Ellipsoid(center=c, radii=PEPPER_RADII, color=PALETTE["pepper"], instance=PEPPER_ID)
    stem_z = c[2] + PEPPER_RADII[2] + STEM_HEIGHT / 2 - 0.006
    stem = Cylinder(center=(c[0], c[1], stem_z), radius=STEM_RADIUS, half_height=STEM_HEIGHT / 2,
                    color=PALETTE["pepper_stem"], instance=PEPPER_ID)
    return [body, stem]


def _board(b: Board) -> list[Primitive]:
    return [Box(center=(*b.center, b.thickness / 2), yaw=b.yaw, half=(*b.half, b.thickness / 2),
                color=PALETTE["cutting_board"], instance=BOARD_ID)]


def _stove(s: Stove) -> list[Primitive]:
    body = Box(center=(*s.center, s.height / 2), half=(*s.half, s.height / 2), color=PALETTE["stove"], instance=STOVE_ID)
    burner = Cylinder(center=(*s.center, s.height + 0.002), radius=min(s.half) * 0.92, half_height=0.002,
                      color=PALETTE["burner"], instance=STOVE_ID)
    return [body, burner]


def _pan(p: Pan) -> list[Primitive]:
    cup = Cup(center=(*p.center, p.base_z), radius=p.radius, inner_radius=p.inner_radius, height=p.height,
              floor=p.floor, color=PALETTE["pan"], inner_color=PALETTE["pan_inside"], instance=PAN_ID)
    reach = p.radius + p.handle_length / 2 - 0.005
    hx, hy = p.center[0] + reach * np.cos(p.handle_yaw), p.center[1] + reach * np.sin(p.handle_yaw)
    handle = Box(center=(hx, hy, p.base_z + p.height - 0.012), yaw=p.handle_yaw,
                 half=(p.handle_length / 2, 0.014, 0.009), color=PALETTE["pan"], instance=PAN_ID)
    return [cup, handle]


def _spoon(s: Spoon) -> list[Primitive]:
    direction = np.array([np.cos(s.yaw), np.sin(s.yaw)])
    bowl_len = s.length * 0.32
    bowl_c = np.asarray(s.center) + direction * (s.length / 2 - bowl_len / 2)
    handle_c = np.asarray(s.center) - direction * (bowl_len / 2)
    color = PALETTE["spoon"]
    bowl = Ellipsoid(center=(*bowl_c, 0.008), yaw=s.yaw, radii=(bowl_len / 2, 0.03, 0.011), color=color, instance=SPOON_ID)
    handle = Box(center=(*handle_c, 0.007), yaw=s.yaw, half=((s.length - bowl_len) / 2, 0.012, 0.007),
                 color=color, instance=SPOON_ID)
    return [bowl, handle]


def distractor_primitives(d: Distractor, instance: int) -> list[Primitive]:
    common = dict(yaw=d.yaw, color=d.color, pattern=d.pattern, pattern_color=d.pattern_color, instance=instance)
    half_h = d.height / 2
    if d.shape == "box":
        return [Box(center=(*d.center, half_h), half=(d.footprint[0] / 2, d.footprint[1] / 2, half_h), **common)]
    if d.shape == "cylinder":
        return [Cylinder(center=(*d.center, half_h), radius=d.footprint[0] / 2, half_height=half_h, **common)]
    if d.shape == "ellipsoid":
        return [Ellipsoid(center=(*d.center, half_h), radii=(d.footprint[0] / 2, d.footprint[1] / 2, half_h), **common)]
    if d.shape == "polygon":
        return [Prism(center=(*d.center, half_h), vertices=np.asarray(d.vertices, dtype=np.float64), half_height=half_h, **common)]
    raise ValueError(f"unknown distractor shape {d.shape!r}")


def scene_entities(scene: Scene) -> list[Entity]:
    """The static instances of a scene (all but the robot and the pepper), ids fixed above."""
    lay = scene.layout
    entities = [
        Entity(PAN_ID, "pan", INSTANCE_LABEL["pan"], _pan(lay.pan)),
        Entity(BOARD_ID, "cutting_board", INSTANCE_LABEL["cutting_board"], _board(lay.board)),
        Entity(STOVE_ID, "stove", INSTANCE_LABEL["stove"], _stove(lay.stove)),
    ]
    if scene.spoon is not None:
        entities.append(Entity(SPOON_ID, "spoon", INSTANCE_LABEL["spoon"], _spoon(scene.spoon)))
    for i, d in enumerate(scene.distractors):
        ident = FIRST_DISTRACTOR_ID + i
        entities.append(Entity(ident, d.name, DISTRACTOR_LABEL, distractor_primitives(d, ident)))
    return entities
