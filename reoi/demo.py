"""`reoi demo`: the whole stack on this machine, one decision, and an HTML report.

Starts the six processes (reoi.stack.Stack, embedded backends, free loopback ports), waits for
/readyz, builds a simulator scene with novel distractors (sim/distractors/default.json) and K=8
plans of T=8 steps from the plan sampler, sends one POST /v1/select (return_frames=true) and
writes, under out/demo/:
    request.json    the exact request body sent
    decision.json   the gateway's answer (also printed)
    report.html     self-contained (images as data URLs): observation, detected distractors
                    (numbered overlay + boxes), inpainted observation, and per plan the direct
                    frames (/v1/reimagine mode=direct), the reimagined composited frames, the
                    verdict and reason, and -- it is our simulator -- the true future frames and
                    the true outcome.
    images/*.png    the report's main images, to look at without a browser
then stops the processes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shared.settings import REPO_ROOT

OUT_DIR = REPO_ROOT / "out" / "demo"
DISTRACTOR_FILE = REPO_ROOT / "sim" / "distractors" / "default.json"
DEMO_SEED, DEMO_PLANS, DEMO_STEPS = 3, 8, 8


@dataclass
class DemoScene:
    sim: Any                # sim.simulator.Simulator, at the observed state
    observation: np.ndarray  # H,W,3 uint8
    proprio: list[float]    # gripper x, y, z, closed
    plans: np.ndarray       # K,T,4 float32
    modes: list[str]        # the sampler's mode name per plan

    def select_body(self, mode: str = "reoi", return_frames: bool = False) -> dict:
        from shared.tensors import encode_png

        return {
            "observation": encode_png(self.observation), "proprio": self.proprio,
            "plans": np.round(self.plans.astype(np.float64), 4).tolist(), "mode": mode, "return_frames": return_frames,
        }

    def true_futures(self) -> list[tuple[np.ndarray, Any]]:
        """Per plan: (frames T,H,W,3 uint8, the simulator's EpisodeRecord) of really executing it."""
        return [(r.rgb, r.record) for r in (self.sim.rollout(plan) for plan in self.plans)]


def make_scene(seed: int = DEMO_SEED, plans: int = DEMO_PLANS, steps: int = DEMO_STEPS) -> DemoScene:
    """A simulator scene with novel distractors and `plans` candidate plans of `steps` actions."""
    from sim.distractor_spec import load_distractors
    from sim.plans import sample_plans
    from sim.simulator import Simulator

    sim = Simulator.from_seed(seed, distractors=load_distractors(DISTRACTOR_FILE))
    obs = sim.observe()
    sampled, modes = sample_plans(sim.scene.layout, plans, np.random.default_rng(seed), horizon=steps, start=obs.proprio[:3])
    proprio = [round(float(v), 4) for v in obs.proprio]
    return DemoScene(sim=sim, observation=obs.rgb, proprio=proprio, plans=sampled, modes=modes)
