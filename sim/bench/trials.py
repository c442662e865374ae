"""A benchmark trial: a random scene with 1-3 novel distractors, K candidate plans, and the truth.

Shapes: observation H,W,3 uint8; plans K,T,4 float32; true frames K,T,H,W,3 uint8; true instances
K,T,H,W int32 (ids of sim.scene; distractors >= FIRST_DISTRACTOR_ID); true depth K,T,H,W float32 (m).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from sim.plans import sample_plans
from sim.scene import FIRST_DISTRACTOR_ID
from sim.simulator import EpisodeRecord, Simulator


@dataclass
class Trial:
    index: int
    seed: int
    sim: Simulator
    observation: np.ndarray      # H,W,3 uint8
    obs_instances: np.ndarray    # H,W int32
    proprio: list[float]
    plans: np.ndarray            # K,T,4 float32
    modes: list[str]             # sampler mode per plan
    true_rgb: np.ndarray         # K,T,H,W,3 uint8
    true_instances: np.ndarray   # K,T,H,W int32
    true_depth: np.ndarray       # K,T,H,W float32
    records: list[EpisodeRecord]  # per plan: what executing it does
    clean_observation: np.ndarray  # H,W,3 uint8: the same scene without its distractors
    target_centroid: Callable[[np.ndarray], tuple[float, float] | None] | None = None  # None: the kitchen's pepper

    @property
    def outcomes(self) -> "Outcomes":
        """What executing each plan does (the truth a method's choice is scored by)."""
        return Outcomes([bool(r.success) for r in self.records], [bool(r.collision) for r in self.records])

    @property
    def good(self) -> np.ndarray:
        """K bool: the simulator says the plan completes the task without any collision."""
        return self.outcomes.good

    @property
    def distractor_mask(self) -> np.ndarray:
        """H,W bool: distractor pixels of the observation."""
        return self.obs_instances >= FIRST_DISTRACTOR_ID

    def distractor_ids(self) -> list[int]:
        return [int(i) for i in np.unique(self.obs_instances) if i >= FIRST_DISTRACTOR_ID]

    @property
    def hits_distractor(self) -> np.ndarray:
        """K bool: executing the plan runs into one of the novel distractors (not the scene's own objects)."""
        names = {d.name for d in self.sim.scene.distractors}
        return np.array([bool(names.intersection(r.collided_with)) for r in self.records])

    def label(self, k: int) -> str:
        """good | collision | fails (the simulator's verdict on plan k)."""
        return self.outcomes.label(k)

    def execute(self, k: int | None) -> dict[str, Any]:
        """The outcome of executing plan k (None = escalated: nothing runs)."""
        return self.outcomes.execute(k)


@dataclass(frozen=True)
class Outcomes:
    """Per plan k: does executing it complete the task (`success`), does it collide (`collision`)? The part of a
    trial's truth that scores a choice; JSON-able, so a captured trial (sim.bench.capture) carries it."""

    success: list[bool]
    collision: list[bool]

    @property
    def good(self) -> np.ndarray:
        """K bool: the plan completes the task without any collision."""
        return np.array([s and not c for s, c in zip(self.success, self.collision)])

    def label(self, k: int) -> str:
        """good | collision | fails."""
        return "collision" if self.collision[k] else ("good" if self.success[k] else "fails")

    def execute(self, k: int | None) -> dict[str, Any]:
        """The outcome of executing plan k (None = escalated: nothing runs)."""
        if k is None:
            return {"success": False, "collision": False, "escalated": True}
        return {"success": bool(self.success[k] and not self.collision[k]), "collision": bool(self.collision[k]),
                "escalated": False}


def trial_seeds(seed: int, n: int) -> list[int]:
    return [int(s) for s in np.random.default_rng(seed).integers(0, 2**31 - 1, size=n)]


def make_trial(index: int, seed: int, specs, plans: int, horizon: int) -> Trial:
    """Scene `seed` with 1-3 distractors from `specs`, `plans` plans of `horizon` steps, each rolled out for real."""
    sim = Simulator.from_seed(seed, distractors=specs, n_distractors=(1, 3))
    obs = sim.observe()
    sampled, modes = sample_plans(sim.scene.layout, plans, np.random.default_rng(seed + 1), horizon=horizon,
                                  start=obs.proprio[:3])
    rolls = [sim.rollout(p) for p in sampled]
    clean = Simulator(dataclasses.replace(sim.scene, distractors=[]), sim.renderer)
    return Trial(
        index=index, seed=seed, sim=sim, observation=obs.rgb, obs_instances=obs.instances.astype(np.int32),
        proprio=[round(float(v), 4) for v in obs.proprio], plans=sampled, modes=modes,
        true_rgb=np.stack([r.rgb for r in rolls]), true_instances=np.stack([r.instances for r in rolls]).astype(np.int32),
        true_depth=np.stack([r.depth for r in rolls]).astype(np.float32), records=[r.record for r in rolls],
        clean_observation=clean.observe().rgb,
    )


def demo_scene(seed: int, plans: int, steps: int, distractor_file):
    """The kitchen's demo scene -> (simulator at the observed state, observation, proprio, plans K,T,4, modes)."""
    from sim.distractor_spec import load_distractors

    sim = Simulator.from_seed(seed, distractors=load_distractors(distractor_file))
    obs = sim.observe()
    sampled, modes = sample_plans(sim.scene.layout, plans, np.random.default_rng(seed), horizon=steps, start=obs.proprio[:3])
    return sim, obs.rgb, [round(float(v), 4) for v in obs.proprio], sampled, modes
