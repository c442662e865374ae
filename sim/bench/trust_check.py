"""Does the trust region notice novel distractors? In-region rates on the same scenes with and without them.

For `scenes` random task configurations (sim.sampling draws distractors last, so a scene and its
distractor-free twin are identical otherwise), K plans from sim.plans.sample_plans each, the world
model's observation latent (one frame + proprio, as the gateway sends it) is checked against the
region. Reports, per condition: the fraction of (observation, plan) pairs inside the region, the mean
distance to the nearest trusted point, and the mean distance in the observation block alone (the
part a distractor can move) and the fraction of observations within r in that block alone.
"""

from __future__ import annotations

import numpy as np

from sim.bench.trials import trial_seeds
from sim.distractor_spec import load_distractors
from sim.plans import sample_plans
from sim.simulator import Simulator


def _obs_block_distance(region, obs_latent: np.ndarray) -> float:
    emb = region.embedding
    q = emb.obs_block(obs_latent[None])[0] / np.sqrt(2.0)
    pts = region.points[:, : len(emb.components)].astype(np.float64)
    return float(np.sqrt(((pts - q) ** 2).sum(1).min()))


def in_region_rates(runtime, region, distractor_file, scenes: int = 20, plans: int = 8, horizon: int = 8,
                    seed: int = 123) -> dict[str, dict[str, float]]:
    """-> {"in_distribution": {...}, "distractors": {...}} with in_region_rate, mean_distance, mean_obs_distance."""
    specs = load_distractors(distractor_file)
    stats: dict[str, list] = {"in_distribution": [], "distractors": []}
    for s in trial_seeds(seed, scenes):
        for name, sim in (("in_distribution", Simulator.from_seed(s)), ("distractors", Simulator.from_seed(s, specs))):
            obs = sim.observe()
            sampled, _ = sample_plans(sim.scene.layout, plans, np.random.default_rng(s + 1), horizon=horizon,
                                      start=obs.proprio[:3])
            out = runtime.rollout_numpy(obs.rgb[None], sampled, obs.proprio)
            lat = out["obs_latent"][0]
            checks = region.check(lat, sampled)
            stats[name].append(([c[0] for c in checks], [c[1] for c in checks], _obs_block_distance(region, lat)))
    return {name: {"in_region_rate": float(np.mean([x for r in rows for x in r[0]])),
                   "mean_distance": float(np.mean([x for r in rows for x in r[1]])),
                   "mean_obs_distance": float(np.mean([r[2] for r in rows])),
                   "obs_in_region_rate": float(np.mean([r[2] <= region.radius for r in rows])), "pairs": sum(len(r[0]) for r in rows)}
            for name, rows in stats.items()}
