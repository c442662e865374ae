"""The ground-truth simulator: one step = move the gripper toward a waypoint, then apply the
gripper command (grasp within a radius of the pepper / release, the pepper then drops).

Plan convention: a plan is T actions (x, y, z, g); frame 0 is observed before the first action
and frame t after action t.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from shared.constants import ACTION_HIGH, ACTION_LOW, GRIPPER_CLOSE_THRESHOLD, MAX_STEP_DISTANCE
from sim.physics import colliding_names, pepper_collision_points, support_height
from sim.render import BlobShadow, Renderer
from sim.robot import robot_collision_points, robot_primitives
from sim.scene import PEPPER_ID, PEPPER_RADII, ROBOT_ID, Scene, pepper_primitives, scene_entities

SUBSTEP_DISTANCE = 0.015      # collision-check resolution along the move
GRASP_RADIUS = 0.045          # grasp point within this of the pepper centre grasps it
IN_PAN_MARGIN = 0.02          # pepper centre must be this far inside the pan's inner wall
GRIPPER_SHADOW_RADIUS = 0.055


@dataclass(frozen=True)
class InstanceInfo:
    id: int
    name: str
    label: str


@dataclass
class Observation:
    rgb: np.ndarray                       # H,W,3 uint8
    proprio: np.ndarray                   # (4,) float32: gripper x, y, z, closed 0/1
    depth: np.ndarray | None = None       # H,W float32 metres along the optical axis (evaluation only)
    instances: np.ndarray | None = None   # H,W int32 instance ids, 0 = background/table (evaluation only)


@dataclass
class StepEvents:
    grasped: bool = False
    released: bool = False
    collision: bool = False
    collided_with: list[str] = field(default_factory=list)
    success: bool = False                 # pepper resting in the pan and no collision so far


@dataclass
class EpisodeRecord:
    steps: int = 0
    collision: bool = False
    collided_with: list[str] = field(default_factory=list)
    grasped: bool = False
    success: bool = False


@dataclass
class Rollout:
    rgb: np.ndarray           # T,H,W,3 uint8: frame after each action
    depth: np.ndarray         # T,H,W float32
    instances: np.ndarray     # T,H,W int32
    proprio: np.ndarray       # T,4 float32
    events: list[StepEvents]
    record: EpisodeRecord     # cumulative, from the state the rollout started at


@dataclass
class _State:
    gripper: np.ndarray
    closed: bool
    holding: bool
    pepper: np.ndarray
    record: EpisodeRecord


_DEFAULT_RENDERER: Renderer | None = None


def default_renderer() -> Renderer:
    global _DEFAULT_RENDERER
    if _DEFAULT_RENDERER is None:
        _DEFAULT_RENDERER = Renderer()
    return _DEFAULT_RENDERER


class Simulator:
    def __init__(self, scene: Scene, renderer: Renderer | None = None) -> None:
        self.scene = scene
        self.renderer = renderer or default_renderer()
        self.entities = scene_entities(scene)
        self._static = self.renderer.static_layer([p for e in self.entities for p in e.primitives])
        self.instance_table = [InstanceInfo(ROBOT_ID, "robot", "robot"), InstanceInfo(PEPPER_ID, "pepper", "target")]
        self.instance_table += [InstanceInfo(e.id, e.name, e.label) for e in self.entities]
        self.reset()

    @classmethod
    def from_seed(cls, seed: int, distractors=None, **sample_kwargs) -> "Simulator":
        from sim.sampling import sample_scene

        return cls(sample_scene(np.random.default_rng(seed), distractors, **sample_kwargs))

    # --- state --------------------------------------------------------------------------------
    def reset(self) -> Observation:
        self.state = _State(np.asarray(self.scene.gripper_start, dtype=np.float64), False, False,
                            np.asarray(self.scene.layout.pepper, dtype=np.float64), EpisodeRecord())
        return self.observe()

    @property
    def record(self) -> EpisodeRecord:
        return self.state.record

    @property
    def pepper_position(self) -> np.ndarray:
        return self.state.pepper.copy()

    def proprio(self) -> np.ndarray:
        s = self.state
        return np.array([*s.gripper, float(s.closed)], dtype=np.float32)

    def observe(self) -> Observation:
        s = self.state
        moving = robot_primitives(s.gripper, s.closed, s.holding, ROBOT_ID) + pepper_primitives(s.pepper)
        shadows = [BlobShadow(tuple(s.gripper), GRIPPER_SHADOW_RADIUS)]
        if not s.holding:
            shadows.append(BlobShadow(tuple(s.pepper), PEPPER_RADII[0]))
        frame = self.renderer.render(self._static, moving, shadows)
        return Observation(frame.rgb, self.proprio(), frame.depth, frame.instances)

    # --- dynamics -----------------------------------------------------------------------------
    def _collisions_along(self, start: np.ndarray, end: np.ndarray) -> list[str]:
        s = self.state
        n_sub = max(1, int(np.ceil(np.linalg.norm(end - start) / SUBSTEP_DISTANCE)))
        hits: list[str] = []
        for k in range(1, n_sub + 1):
            pos = start + (end - start) * (k / n_sub)
            points, margins = robot_collision_points(pos, s.closed, s.holding)
            if s.holding:
                pp, pm = pepper_collision_points(pos)
                points, margins = np.vstack([points, pp]), np.r_[margins, pm]
            hits += [h for h in colliding_names(points, margins, self.entities, {PEPPER_ID}) if h not in hits]
        return hits

    def pepper_in_pan(self) -> bool:
        s, pan = self.state, self.scene.layout.pan
        inside = np.hypot(*(s.pepper[:2] - np.asarray(pan.center))) <= pan.inner_radius - IN_PAN_MARGIN
        resting = abs(s.pepper[2] - (pan.floor_z + PEPPER_RADII[2])) < 1e-3
        return bool(inside and resting and not s.holding)

    def step(self, action) -> tuple[Observation, StepEvents]:
        s = self.state
        a = np.clip(np.asarray(action, dtype=np.float64), ACTION_LOW, ACTION_HIGH)
        target = a[:3]
        delta = target - s.gripper
        dist = float(np.linalg.norm(delta))
        if dist > MAX_STEP_DISTANCE:
            target = s.gripper + delta * (MAX_STEP_DISTANCE / dist)
        events = StepEvents(collided_with=self._collisions_along(s.gripper, target))
        s.gripper = target
        close = bool(a[3] > GRIPPER_CLOSE_THRESHOLD)
        if close and not s.closed:
            s.closed = True
            if not s.holding and np.linalg.norm(s.gripper - s.pepper) <= GRASP_RADIUS:
                s.holding = events.grasped = True
        elif not close and s.closed:
            s.closed = False
            if s.holding:
                s.holding, events.released = False, True
                bottom = s.gripper[2] - PEPPER_RADII[2]
                ground = support_height((s.gripper[0], s.gripper[1]), bottom, self.entities, {PEPPER_ID})
                s.pepper = np.array([s.gripper[0], s.gripper[1], ground + PEPPER_RADII[2]])
        if s.holding:
            s.pepper = s.gripper.copy()
        rec = s.record
        rec.steps += 1
        events.collision = bool(events.collided_with)
        rec.collision |= events.collision
        rec.collided_with += [h for h in events.collided_with if h not in rec.collided_with]
        rec.grasped |= events.grasped
        rec.success = self.pepper_in_pan() and not rec.collision
        events.success = rec.success
        return self.observe(), events

    def rollout(self, plan: np.ndarray) -> Rollout:
        """Run plan: T,4 from the current state; the simulator's state is restored afterwards."""
        saved = copy.deepcopy(self.state)
        frames, depths, insts, props, events = [], [], [], [], []
        try:
            for action in np.asarray(plan, dtype=np.float64):
                obs, ev = self.step(action)
                frames.append(obs.rgb), depths.append(obs.depth), insts.append(obs.instances)
                props.append(obs.proprio), events.append(ev)
            record = copy.deepcopy(self.state.record)
        finally:
            self.state = saved
        return Rollout(np.stack(frames), np.stack(depths), np.stack(insts), np.stack(props), events, record)
