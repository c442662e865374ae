"""The push simulator: a scene, actions in, rendered frames and the truth out (the kitchen's Simulator API).

`rollout(plan)` (T,2 waypoints, from the current state, which is restored afterwards) -> PushRollout with
frames 1..T (rgb, instances, depth, proprio) and `record`: success (IN_ZONE_FRAC of the block in the goal
zone after the last step), collision (the pusher or the block touched a distractor in any step, with whom).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from sim.distractor_spec import DistractorSpec
from sim.push import physics
from sim.push import scene as S
from sim.push.render import render
from sim.simulator import InstanceInfo


@dataclass
class PushFrame:
    rgb: np.ndarray          # H,W,3 uint8
    instances: np.ndarray    # H,W int32
    depth: np.ndarray        # H,W float32 m
    proprio: np.ndarray      # 2 float32: the pusher's x, y


@dataclass
class PushRecord:
    steps: int = 0
    collision: bool = False
    collided_with: list[str] = field(default_factory=list)
    collision_step: int | None = None
    success: bool = False
    in_zone: float = 0.0     # share of the block's area inside the goal zone at the end
    block_to_goal_m: float = 0.0


@dataclass
class PushRollout:
    rgb: np.ndarray          # T,H,W,3 uint8
    instances: np.ndarray    # T,H,W int32
    depth: np.ndarray        # T,H,W float32
    proprio: np.ndarray      # T,2 float32
    record: PushRecord

    @property
    def success(self) -> bool:
        return self.record.success

    @property
    def collision(self) -> bool:
        return self.record.collision


_LOCAL = (np.stack(np.meshgrid(np.linspace(-1, 1, 9), np.linspace(-1, 1, 9)), -1).reshape(-1, 2) * S.BLOCK_HALF * 8 / 9)


def in_zone(block: tuple[float, float, float], goal: tuple[float, float]) -> float:
    """Share of the block's area (sampled on a 9x9 grid) inside the goal zone."""
    c, s = np.cos(block[2]), np.sin(block[2])
    pts = _LOCAL @ np.array([[c, s], [-s, c]]) + block[:2]
    return float(np.mean(np.all(np.abs(pts - goal) <= S.GOAL_HALF, axis=1)))


class PushSimulator:
    def __init__(self, scene: S.PushScene, margin: float = 0.0):
        self.scene = copy.deepcopy(scene)
        self.initial = copy.deepcopy(scene)
        self.margin = margin
        self._cmaps = physics.clearance_maps(scene)
        self.instance_table = [InstanceInfo(S.PUSHER_ID, "pusher", "robot"), InstanceInfo(S.BLOCK_ID, "block", "target"),
                               InstanceInfo(S.GOAL_ID, "goal zone", "goal")]
        self.instance_table += [InstanceInfo(S.FIRST_DISTRACTOR_ID + i, d.name, "object") for i, d in enumerate(scene.distractors)]

    @classmethod
    def from_seed(cls, seed: int, distractors: list[DistractorSpec] | None = None) -> "PushSimulator":
        return cls(S.random_scene(np.random.default_rng(int(seed)), distractors))

    def reset(self) -> PushFrame:
        self.scene = copy.deepcopy(self.initial)
        return self.observe()

    def observe(self) -> PushFrame:
        rgb, ids, depth = render(self.scene)
        return PushFrame(rgb, ids, depth, np.asarray(self.scene.pusher, np.float32))

    def without_distractors(self) -> "PushSimulator":
        """The same scene (current state) without its distractors."""
        return PushSimulator(self.scene.without_distractors(), self.margin)

    def rollout(self, plan: np.ndarray) -> PushRollout:
        """Executes T,2 waypoints from the current state; the state is restored afterwards."""
        saved = copy.deepcopy(self.scene)
        frames, record = [], PushRecord()
        try:
            for t, a in enumerate(np.asarray(plan, dtype=np.float64).reshape(-1, 2)):
                hit = physics.step(self.scene, a, self._cmaps, self.margin)
                for i in sorted(hit):
                    name = self.scene.distractors[i].name
                    if name not in record.collided_with:
                        record.collided_with.append(name)
                if hit and record.collision_step is None:
                    record.collision, record.collision_step = True, t
                frames.append(self.observe())
            record.steps = len(frames)
            record.in_zone = in_zone(self.scene.block, self.scene.goal)
            record.success = record.in_zone >= S.IN_ZONE_FRAC
            bx, by, _ = self.scene.block
            record.block_to_goal_m = float(np.hypot(bx - self.scene.goal[0], by - self.scene.goal[1]))
        finally:
            self.scene = saved
        return PushRollout(rgb=np.stack([f.rgb for f in frames]), instances=np.stack([f.instances for f in frames]),
                           depth=np.stack([f.depth for f in frames]), proprio=np.stack([f.proprio for f in frames]),
                           record=record)
