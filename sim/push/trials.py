"""Benchmark trials and the demo scene for the push embodiment (the kitchen's sim.bench.trials.Trial).

A trial's scene has 1-3 distractors from the file, placed so that the straight push of the block to the
goal zone is clear of them (re-drawn, deterministically from the seed, until it is): some candidate
plans reach the zone without a collision, others run over a distractor or push the block into one.
"""

from __future__ import annotations

import numpy as np

from sim.bench.trials import Trial
from sim.push import plans as P
from sim.push import scene as S
from sim.push.simulator import PushSimulator

SCENE_TRIES = 20
PUSH_CLEARANCE_M = 0.02    # the straight push passes every distractor at least this far (a clear good plan exists)
BLOCK_MIN_RED = 120        # a pixel is the block's red when R exceeds this ...
BLOCK_RED_MARGIN = 70      # ... and G and B by this much (no push palette or distractor colour is that red)
BLOCK_MIN_PX = 6


def trial_scene(seed: int, specs) -> PushSimulator:
    """Scene `seed` with distractors that leave the straight push to the goal zone free by PUSH_CLEARANCE_M."""
    scene = None
    for attempt in range(SCENE_TRIES):
        scene = S.random_scene(np.random.default_rng([seed, attempt]), specs)
        straight = P.pace_path(P.push_path(scene.pusher, scene.block, scene.goal), 12, S.MAX_STEP_M)
        if not PushSimulator(scene, margin=PUSH_CLEARANCE_M).rollout(straight).collision:
            break
    return PushSimulator(scene)


def block_centroid(frame: np.ndarray) -> tuple[float, float] | None:
    """frame: H,W,3 uint8 -> (x, y) centroid of the red block's pixels, or None if fewer than BLOCK_MIN_PX."""
    rgb = frame.astype(np.int16)
    mask = (rgb[..., 0] > BLOCK_MIN_RED) & (rgb[..., 0] - np.maximum(rgb[..., 1], rgb[..., 2]) > BLOCK_RED_MARGIN)
    if mask.sum() < BLOCK_MIN_PX:
        return None
    ys, xs = np.nonzero(mask)
    return float(xs.mean()), float(ys.mean())


def make_trial(index: int, seed: int, specs, plans: int, horizon: int) -> Trial:
    sim = trial_scene(seed, specs)
    obs = sim.observe()
    sampled, modes = P.sample_plans(sim.scene, plans, np.random.default_rng(seed + 1), steps=horizon)
    rolls = [sim.rollout(p) for p in sampled]
    return Trial(
        index=index, seed=seed, sim=sim, observation=obs.rgb, obs_instances=obs.instances.astype(np.int32),
        proprio=[round(float(v), 4) for v in obs.proprio], plans=sampled, modes=modes,
        true_rgb=np.stack([r.rgb for r in rolls]), true_instances=np.stack([r.instances for r in rolls]).astype(np.int32),
        true_depth=np.stack([r.depth for r in rolls]).astype(np.float32), records=[r.record for r in rolls],
        clean_observation=sim.without_distractors().observe().rgb, target_centroid=block_centroid,
    )


def demo_scene(seed: int, plans: int, steps: int, distractor_file):
    """-> (simulator at the observed state, observation H,W,3, proprio [x, y], plans K,T,2, modes)."""
    from sim.distractor_spec import load_distractors

    sim = trial_scene(seed, load_distractors(distractor_file))
    obs = sim.observe()
    sampled, modes = P.sample_plans(sim.scene, plans, np.random.default_rng(seed), steps=steps)
    return sim, obs.rgb, [round(float(v), 4) for v in obs.proprio], sampled, modes
