"""Training and evaluation renders from the simulator: rgb, ground-truth depth and instance ids.

Training scenes carry random distractors of our own making (`random_specs`: random shapes, colours,
sizes, patterns in the simulator's DistractorSpec format), never the shipped distractor files,
which are the test set. The gripper is posed across the workspace and next to objects, so the
network sees the robot in front of and behind things.

    rgb: N,H,W,3 uint8    depth: N,H,W float32 metres along the optical axis    instances: N,H,W int32
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.constants import ACTION_HIGH, ACTION_LOW
from sim.distractor_spec import DistractorSpec
from sim.sampling import sample_scene
from sim.scene import Distractor
from sim.simulator import Simulator, default_renderer

SHAPES = ("box", "cylinder", "ellipsoid", "polygon")
PATTERNS = ("solid", "solid", "stripes", "checker")
SPEC_SIZE = (0.04, 0.24)          # metres: footprint extent range of random kinds
SPEC_HEIGHT = (0.03, 0.28)
GRIPPER_Z = (0.02, ACTION_HIGH[2])
NEAR_OBJECT_XY = 0.16             # a "near" pose is within this of a distractor's centre (x, y)
NEAR_FRACTION = 0.6               # share of poses placed next to a distractor


@dataclass
class Renders:
    rgb: np.ndarray        # N,H,W,3 uint8
    depth: np.ndarray      # N,H,W float32
    instances: np.ndarray  # N,H,W int32

    def __len__(self) -> int:
        return len(self.rgb)


def empty_scene_depth() -> np.ndarray:
    """H,W float32: depth of the room and table with nothing on it (the network's prior)."""
    renderer = default_renderer()
    return renderer.render(renderer.static_layer([]), []).depth


def _color(rng: np.random.Generator) -> list[int]:
    return [int(v) for v in rng.integers(0, 256, 3)]


def random_spec(rng: np.random.Generator, index: int) -> DistractorSpec:
    """One random distractor kind (shape, size and height ranges, 1-2 colours, a pattern)."""
    shape = SHAPES[int(rng.integers(len(SHAPES)))]
    lo = rng.uniform(SPEC_SIZE[0], SPEC_SIZE[1] * 0.8, 2)
    size = [(float(a), float(a * rng.uniform(1.0, 1.3))) for a in lo]
    size = [(a, min(b, SPEC_SIZE[1])) for a, b in size]
    h = float(rng.uniform(*SPEC_HEIGHT))
    pattern = PATTERNS[int(rng.integers(len(PATTERNS)))]
    vertices = None
    if shape == "polygon":
        n = int(rng.integers(3, 8))
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radii = rng.uniform(0.5, 1.0, n)
        vertices = [(float(r * np.cos(a)), float(r * np.sin(a))) for r, a in zip(radii, angles)]
    return DistractorSpec(
        name=f"random_{index}", shape=shape, size=size, height=(h, h * float(rng.uniform(1.0, 1.3))),
        colors=[_color(rng) for _ in range(int(rng.integers(1, 3)))], pattern=pattern,
        pattern_colors=None if pattern == "solid" else [_color(rng)], vertices=vertices,
    )


def random_specs(rng: np.random.Generator, n: int) -> list[DistractorSpec]:
    return [random_spec(rng, i) for i in range(n)]


def near_pose(rng: np.random.Generator, target: Distractor) -> np.ndarray:
    """(3,) a gripper position next to `target`: half just behind it and low (so it is partly hidden),
    half anywhere around it."""
    centre = np.asarray(target.center, dtype=np.float64)
    if rng.random() < 0.5:
        xy = centre + (rng.uniform(-0.06, 0.06), target.footprint_radius + rng.uniform(0.0, 0.1))
        return np.array([xy[0], xy[1], rng.uniform(GRIPPER_Z[0], target.height + 0.04)])
    xy = centre + rng.uniform(-NEAR_OBJECT_XY, NEAR_OBJECT_XY, 2)
    return np.array([xy[0], xy[1], rng.uniform(GRIPPER_Z[0], GRIPPER_Z[1] * 0.7)])


def random_gripper(rng: np.random.Generator, sim: Simulator, near_fraction: float = NEAR_FRACTION) -> np.ndarray:
    """(3,) a gripper position: anywhere in the action box, or (with probability `near_fraction` when the
    scene has distractors) next to one (in front/behind/above)."""
    if sim.scene.distractors and rng.random() < near_fraction:
        grip = near_pose(rng, sim.scene.distractors[int(rng.integers(len(sim.scene.distractors)))])
    else:
        grip = np.r_[rng.uniform(ACTION_LOW[:2], ACTION_HIGH[:2]), rng.uniform(*GRIPPER_Z)]
    return np.clip(grip, ACTION_LOW[:3], ACTION_HIGH[:3])


def pose_robot(sim: Simulator, gripper: np.ndarray, closed: bool, holding: bool) -> None:
    """Put the gripper at `gripper` (a held pepper moves with it) without simulating the motion."""
    s = sim.state
    s.gripper, s.closed, s.holding = np.asarray(gripper, dtype=np.float64), closed or holding, holding
    if holding:
        s.pepper = s.gripper.copy()


def render_dataset(
    n_scenes: int, poses_per_scene: int, seed: int,
    specs: list[DistractorSpec] | None = None, n_distractors: tuple[int, int] = (0, 4), progress=None,
    near_fraction: float = NEAR_FRACTION,
) -> Renders:
    """`n_scenes * poses_per_scene` renders; `specs=None` draws random distractor kinds per scene."""
    rng = np.random.default_rng(seed)
    rgb, depth, inst = [], [], []
    for _ in range(n_scenes):
        kinds = specs if specs is not None else random_specs(rng, 4)
        sim = Simulator(sample_scene(rng, kinds, n_distractors=n_distractors, with_spoon=bool(rng.random() < 0.7)))
        for _ in range(poses_per_scene):
            holding = bool(rng.random() < 0.15)
            pose_robot(sim, random_gripper(rng, sim, near_fraction), bool(rng.random() < 0.5), holding)
            obs = sim.observe()
            rgb.append(obs.rgb), depth.append(obs.depth), inst.append(obs.instances)
        if progress is not None:
            progress(poses_per_scene)
    return Renders(np.stack(rgb), np.stack(depth).astype(np.float32), np.stack(inst).astype(np.int32))
