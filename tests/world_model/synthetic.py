"""A tiny synthetic dataset in the simulator's contract format: a coloured square (the "gripper") moves to each
action's (x, y) waypoint over a static background with one fixed block; its colour flips when g > 0.5."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from shared.constants import ACTION_HIGH, ACTION_LOW, IMAGE_SIZE


def _render(pos: np.ndarray, closed: bool, block: np.ndarray, size: int) -> np.ndarray:
    img = np.full((size, size, 3), (200, 180, 150), np.uint8)
    bx, by = block
    img[by : by + 10, bx : bx + 10] = (30, 160, 40)
    px = int((pos[0] - ACTION_LOW[0]) / (ACTION_HIGH[0] - ACTION_LOW[0]) * (size - 8))
    py = int((pos[1] - ACTION_LOW[1]) / (ACTION_HIGH[1] - ACTION_LOW[1]) * (size - 8))
    img[py : py + 8, px : px + 8] = (220, 40, 40) if closed else (40, 40, 220)
    return img


def make_episodes(n: int, horizon: int, seed: int = 0, size: int = IMAGE_SIZE) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    low, high = np.array(ACTION_LOW, np.float32), np.array(ACTION_HIGH, np.float32)
    obs = np.zeros((n, horizon + 1, size, size, 3), np.uint8)
    actions = rng.uniform(low, high, (n, horizon, 4)).astype(np.float32)
    proprio = np.zeros((n, horizon + 1, 4), np.float32)
    for i in range(n):
        block = rng.integers(0, size - 10, 2)
        proprio[i, 0] = [*rng.uniform(low[:3], high[:3]), 0.0]
        for t in range(horizon + 1):
            if t > 0:
                proprio[i, t] = [*actions[i, t - 1, :3], float(actions[i, t - 1, 3] > 0.5)]
            obs[i, t] = _render(proprio[i, t], proprio[i, t, 3] > 0.5, block, size)
    return {"obs": obs, "actions": actions, "proprio": proprio,
            "kind": np.zeros(n, np.int8), "scene_seed": np.arange(n, dtype=np.int64) + seed * 1000}


def write_dataset(folder: Path, n: int = 8, horizon: int = 8, seed: int = 0, shard_size: int = 4) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = make_episodes(n, horizon, seed)
    shards = []
    for s in range(0, n, shard_size):
        name = f"shard_{s // shard_size:03d}.npz"
        np.savez(folder / name, **{k: v[s : s + shard_size] for k, v in data.items()})
        shards.append(name)
    (folder / "manifest.json").write_text(json.dumps({"episodes": n, "horizon": horizon, "shards": shards}))
    return folder
