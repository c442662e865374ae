"""The push simulator: a scene, actions in, rendered frames and the truth out (the kitchen's Simulator API).

`rollout(actions)` (T,2 waypoints) -> PushRollout with frames 1..T (rgb, instances, depth, proprio) and
what happened: success (IN_ZONE_FRAC of the block in the goal zone after the last step), collision (the
pusher or the block touched a distractor in any step) and the block's distance to the zone centre.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from sim.distractor_spec import DistractorSpec
from sim.push import physics
from sim.push import scene as S
from sim.push.render import render


@dataclass
class PushFrame:
    rgb: np.ndarray          # H,W,3 uint8
    instances: np.ndarray    # H,W int32
    depth: np.ndarray        # H,W float32 m
    proprio: np.ndarray      # 2 float32: the pusher's x, y


@dataclass
class PushRollout:
    rgb: np.ndarray          # T,H,W,3 uint8
    instances: np.ndarray    # T,H,W int32
    depth: np.ndarray        # T,H,W float32
    proprio: np.ndarray      # T,2 float32
    success: bool
    collision: bool
    collision_step: int | None
    in_zone: float           # share of the block's area inside the goal zone at the end
    block_to_goal_m: float


_LOCAL = (np.stack(np.meshgrid(np.linspace(-1, 1, 9), np.linspace(-1, 1, 9)), -1).reshape(-1, 2) * S.BLOCK_HALF * 8 / 9)


def in_zone(block: tuple[float, float, float], goal: tuple[float, float]) -> float:
    """Share of the block's area (sampled on a 9x9 grid) inside the goal zone."""
    c, s = np.cos(block[2]), np.sin(block[2])
    pts = _LOCAL @ np.array([[c, s], [-s, c]]) + block[:2]
    return float(np.mean(np.all(np.abs(pts - goal) <= S.GOAL_HALF, axis=1)))


class PushSimulator:
    def __init__(self, scene: S.PushScene, margin: float = 0.0):
        self.initial = copy.deepcopy(scene)
        self.scene = copy.deepcopy(scene)
        self.margin = margin
        self._cmap = physics.clearance_map(scene)

    @classmethod
    def from_seed(cls, seed: int, distractors: list[DistractorSpec] | None = None) -> "PushSimulator":
        return cls(S.random_scene(np.random.default_rng(int(seed)), distractors))

    def reset(self) -> PushFrame:
        self.scene = copy.deepcopy(self.initial)
        return self.observe()

    def observe(self) -> PushFrame:
        rgb, ids, depth = render(self.scene)
        return PushFrame(rgb, ids, depth, np.asarray(self.scene.pusher, np.float32))

    def clean(self) -> "PushSimulator":
        """The same scene (current state) without its distractors."""
        return PushSimulator(self.scene.without_distractors(), self.margin)

    def rollout(self, actions: np.ndarray) -> PushRollout:
        """Executes T,2 waypoints from the current state (the scene keeps the end state)."""
        frames, hit_at = [], None
        for t, a in enumerate(np.asarray(actions, dtype=np.float64).reshape(-1, 2)):
            if physics.step(self.scene, a, self._cmap, self.margin) and hit_at is None:
                hit_at = t
            frames.append(self.observe())
        share = in_zone(self.scene.block, self.scene.goal)
        return PushRollout(
            rgb=np.stack([f.rgb for f in frames]), instances=np.stack([f.instances for f in frames]),
            depth=np.stack([f.depth for f in frames]), proprio=np.stack([f.proprio for f in frames]),
            success=share >= S.IN_ZONE_FRAC, collision=hit_at is not None, collision_step=hit_at, in_zone=share,
            block_to_goal_m=float(np.hypot(self.scene.block[0] - self.scene.goal[0], self.scene.block[1] - self.scene.goal[1])))
