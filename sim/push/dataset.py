"""Push trajectory datasets in the world-model trainer's contract (sim/dataset.py's format, push shapes).

<dir>/manifest.json + <dir>/shard_XXX.npz, each shard holding obs: N,T+1,96,96,3 uint8 (frame 0 before the
first action), actions: N,T,2 float32 (pusher waypoints), proprio: N,T+1,2 float32 (pusher x, y),
kind: N int8 (0 demo: scripted pushes and the bench sampler's plan modes, 1 explore: random waypoints),
scene_seed: N int64. Training scenes have no distractors: that is what makes the bench's novel.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from sim.dataset import KIND_DEMO, KIND_EXPLORE, Manifest, episode_seeds, write_shards
from sim.push import plans as P
from sim.push import scene as S
from sim.push.simulator import PushSimulator

PLAN_MODE_SHARE = 0.35   # share of demos drawn from the bench sampler's modes (sim.push.plans.MODES)


def generate_episode(kind: int, scene_seed: int, steps: int, plan_mode_share: float = PLAN_MODE_SHARE) -> dict[str, np.ndarray]:
    sim = PushSimulator.from_seed(int(scene_seed))
    rng = np.random.default_rng([int(scene_seed), kind])
    if kind == KIND_DEMO:
        if rng.random() < plan_mode_share:
            mode = P.MODES[int(rng.integers(len(P.MODES)))]
            actions = P.plan_of_mode(mode, sim.scene, rng, steps)
        else:
            actions = P.demo(sim.scene, rng, steps)
    else:
        actions = P.explore(sim.scene.pusher, rng, steps, sim.scene.block)
    first = sim.reset()
    roll = sim.rollout(actions)
    return {"obs": np.concatenate([first.rgb[None], roll.rgb]), "actions": actions.astype(np.float32),
            "proprio": np.concatenate([first.proprio[None], roll.proprio]).astype(np.float32)}


def write_dataset(out: str | Path, demos: int, explore: int, steps: int = 12, seed: int = 0, shard_size: int = 200,
                  on_episode: Callable[[], None] | None = None, plan_mode_share: float = PLAN_MODE_SHARE) -> Manifest:
    """plan_mode_share: the share of demos drawn from the bench sampler's modes (full-pace pushes, misses, short
    pushes, ...) instead of the scripted pushes."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = demos + explore
    kinds = np.r_[np.full(demos, KIND_DEMO), np.full(explore, KIND_EXPLORE)].astype(np.int8)
    seeds = episode_seeds(seed, total)
    shards = write_shards(out, kinds, seeds, shard_size,
                          lambda kind, scene_seed: generate_episode(kind, scene_seed, steps, plan_mode_share), on_episode)
    manifest = Manifest(image_size=S.IMAGE_SIZE, steps=steps, episodes=total, seed=seed,
                        kinds={"demo": demos, "explore": explore}, shards=shards,
                        action_low=[-S.TABLE_HALF] * 2, action_high=[S.TABLE_HALF] * 2)
    (out / "manifest.json").write_text(manifest.model_dump_json(indent=2) + "\n")
    return manifest


if __name__ == "__main__":  # python -m sim.push.dataset OUT DEMOS EXPLORE STEPS SEED
    import sys

    o, d, e, t, s = sys.argv[1], *map(int, sys.argv[2:6])
    print(write_dataset(o, d, e, steps=t, seed=s).model_dump_json())
