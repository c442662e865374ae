"""Trajectory datasets (the contract with the world-model trainer; see sim/README.md).

<dir>/manifest.json + <dir>/shard_XXX.npz (np.savez_compressed), each shard holding
  obs: N,T+1,H,W,3 uint8 (frame 0 before the first action), actions: N,T,4 float32,
  proprio: N,T+1,4 float32, kind: N int8 (0 demo, 1 explore), scene_seed: N int64,
  and with ground truth: depth: N,T+1,H,W float16, instances: N,T+1,H,W int16.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from shared.constants import ACTION_DIM, ACTION_HIGH, ACTION_LOW, IMAGE_SIZE, PROPRIO_DIM
from sim.distractor_spec import DistractorSpec
from sim.exploration import explore_trajectory
from sim.plans import DEMO_MODES, PlanMode, modes_by_name, sample_demo
from sim.simulator import Simulator

FORMAT = "reoi-trajectories/1"
KIND_DEMO, KIND_EXPLORE = 0, 1
SEED_HIGH = 2**62


class ShardEntry(BaseModel):
    file: str
    episodes: int = Field(ge=0)


class Manifest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    format: Literal["reoi-trajectories/1"] = FORMAT
    image_size: int = IMAGE_SIZE
    steps: int = Field(ge=1)
    episodes: int = Field(ge=0)
    seed: int
    kinds: dict[Literal["demo", "explore"], int]
    shards: list[ShardEntry]
    action_low: list[float] = Field(default_factory=lambda: list(ACTION_LOW))
    action_high: list[float] = Field(default_factory=lambda: list(ACTION_HIGH))
    with_gt: bool = False
    distractors: str | None = None     # the distractor file used, None for training data
    plan_paced_fraction: float = 0.0   # share of demos at the candidate plans' pace (sim.plans.sample_demo)
    demo_modes: list[str] | None = None   # the demo modes drawn from (None: all of sim.plans.DEMO_MODES)


def episode_seeds(seed: int, count: int) -> np.ndarray:
    """The scene seed (int64) of each episode of a dataset with master `seed`."""
    return np.random.default_rng(seed).integers(0, SEED_HIGH, size=count, dtype=np.int64)


def generate_episode(kind: int, scene_seed: int, steps: int, distractors: list[DistractorSpec] | None,
                     with_gt: bool, plan_paced_fraction: float = 0.0,
                     demo_modes: tuple[PlanMode, ...] = DEMO_MODES) -> dict[str, np.ndarray]:
    """One trajectory in scene `scene_seed` (Simulator.from_seed reproduces the scene). A demo is
    plan-paced (sim.plans.sample_demo) with probability `plan_paced_fraction`, of a mode in `demo_modes`."""
    sim = Simulator.from_seed(int(scene_seed), distractors)
    rng = np.random.default_rng([int(scene_seed), kind])
    start = np.asarray(sim.scene.gripper_start)
    if kind == KIND_DEMO:
        plan_paced = plan_paced_fraction > 0 and rng.random() < plan_paced_fraction
        actions, _ = sample_demo(sim.scene.layout, rng, start, horizon=steps, plan_paced=plan_paced, modes=demo_modes)
    else:
        actions = explore_trajectory(sim.scene.layout, rng, start, steps=steps)
    first = sim.reset()
    roll = sim.rollout(actions)
    episode = {
        "obs": np.concatenate([first.rgb[None], roll.rgb]),
        "actions": actions.astype(np.float32),
        "proprio": np.concatenate([first.proprio[None], roll.proprio]).astype(np.float32),
    }
    if with_gt:
        episode["depth"] = np.concatenate([first.depth[None], roll.depth]).astype(np.float16)
        episode["instances"] = np.concatenate([first.instances[None], roll.instances]).astype(np.int16)
    return episode


def write_shards(out: Path, kinds: np.ndarray, seeds: np.ndarray, shard_size: int,
                 make_episode: Callable[[int, int], dict[str, np.ndarray]],
                 on_episode: Callable[[], None] | None = None) -> list[ShardEntry]:
    """kinds, seeds: N episode kinds and scene seeds -> shard_000.npz, ... in `out` (each the stacked arrays of
    up to shard_size episodes from make_episode(kind, scene_seed), plus their `kind` and `scene_seed`)."""
    shards: list[ShardEntry] = []
    total = len(kinds)
    for shard_index, begin in enumerate(range(0, total, shard_size)):
        end = min(begin + shard_size, total)
        episodes = []
        for i in range(begin, end):
            episodes.append(make_episode(int(kinds[i]), int(seeds[i])))
            if on_episode:
                on_episode()
        arrays = {key: np.stack([e[key] for e in episodes]) for key in episodes[0]}
        arrays["kind"], arrays["scene_seed"] = kinds[begin:end], seeds[begin:end]
        name = f"shard_{shard_index:03d}.npz"
        np.savez_compressed(out / name, **arrays)
        shards.append(ShardEntry(file=name, episodes=end - begin))
    return shards


def write_dataset(out: str | Path, demos: int, explore: int, steps: int = 24, seed: int = 0, shard_size: int = 100,
                  with_gt: bool = False, distractors: list[DistractorSpec] | None = None,
                  distractor_file: str | None = None, on_episode: Callable[[], None] | None = None,
                  plan_paced_fraction: float = 0.0, demo_modes: list[str] | None = None) -> Manifest:
    """Generate demos (kind 0) then explorations (kind 1) and write them in shards; `plan_paced_fraction`
    of the demos move at the candidate plans' pace (see generate_episode); `demo_modes` names the demo
    modes to draw from (sim.plans.MODE_BY_NAME; None: all)."""
    modes = DEMO_MODES if demo_modes is None else modes_by_name(demo_modes)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = demos + explore
    kinds = np.r_[np.full(demos, KIND_DEMO), np.full(explore, KIND_EXPLORE)].astype(np.int8)
    seeds = episode_seeds(seed, total)
    shards = write_shards(out, kinds, seeds, shard_size, lambda kind, scene_seed: generate_episode(
        kind, scene_seed, steps, distractors, with_gt, plan_paced_fraction, modes), on_episode)
    manifest = Manifest(steps=steps, episodes=total, seed=seed, kinds={"demo": demos, "explore": explore},
                        shards=shards, with_gt=with_gt, distractors=distractor_file,
                        plan_paced_fraction=plan_paced_fraction, demo_modes=demo_modes)
    (out / "manifest.json").write_text(manifest.model_dump_json(indent=2) + "\n")
    return manifest


def read_manifest(path: str | Path) -> Manifest:
    return Manifest.model_validate(json.loads((Path(path) / "manifest.json").read_text()))


def _check_shard(arrays: dict[str, np.ndarray], m: Manifest, entry: ShardEntry) -> None:
    n, t, s = entry.episodes, m.steps, m.image_size
    expected = {"obs": ((n, t + 1, s, s, 3), np.uint8), "actions": ((n, t, ACTION_DIM), np.float32),
                "proprio": ((n, t + 1, PROPRIO_DIM), np.float32), "kind": ((n,), np.int8),
                "scene_seed": ((n,), np.int64)}
    if m.with_gt:
        expected |= {"depth": ((n, t + 1, s, s), np.float16), "instances": ((n, t + 1, s, s), np.int16)}
    for key, (shape, dtype) in expected.items():
        if key not in arrays:
            raise ValueError(f"{entry.file}: missing array '{key}'")
        if arrays[key].shape != shape or arrays[key].dtype != dtype:
            raise ValueError(f"{entry.file}: '{key}' is {arrays[key].shape} {arrays[key].dtype}, expected {shape} {np.dtype(dtype)}")


def load_dataset(path: str | Path) -> dict[str, np.ndarray]:
    """All shards concatenated: obs, actions, proprio, kind, scene_seed (+ depth, instances).
    The validated manifest is under key "manifest" (a Manifest, not an array)."""
    path = Path(path)
    manifest = read_manifest(path)
    if sum(e.episodes for e in manifest.shards) != manifest.episodes:
        raise ValueError(f"{path}: shard episode counts do not add up to {manifest.episodes}")
    parts: dict[str, list[np.ndarray]] = {}
    for entry in manifest.shards:
        with np.load(path / entry.file) as shard:
            arrays = {k: shard[k] for k in shard.files}
        _check_shard(arrays, manifest, entry)
        for k, v in arrays.items():
            parts.setdefault(k, []).append(v)
    data: dict = {k: np.concatenate(v) for k, v in parts.items()}
    data["manifest"] = manifest
    return data
