"""`reoi train novelty-bank`: the world model's memory of clean scenes, for patch novelty at serving time.

Scenes: `scenes` clean simulator scenes (spoon clutter, never a distractor: the training distribution) from
scene seeds `seed`, `seed`+1, ...: the first frame and the frames after each step of one sampled 8-step plan
(`frame_stride` apart; the arm in many poses). Their encoder patches (backend.encode_patches, so a DINO-WM
bank is built the same way from its own encoder) are reduced to a greedy coreset of `size` latents.
Threshold: the `quantile` of the highest patch distance per frame over `calib_scenes` other clean scenes
(seeds `calib_seed`...), so about 1 - quantile of clean frames have one patch above ratio 1.0.
No distractor file is read: nothing here can tune on a report set. Another embodiment passes its own clean
frames: `build_bank(backend, cfg, frames=fn)` with fn(seed, scenes, stride) -> F,H,W,3 uint8 (e.g. sim/push's).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from services.world_model.novelty import NoveltyBank, greedy_coreset, nearest_distances

HORIZON = 8


@dataclass(frozen=True)
class BankConfig:
    scenes: int = 200
    seed: int = 20000
    calib_scenes: int = 60
    calib_seed: int = 21000
    frame_stride: int = 2
    size: int = 8000               # 8000 x 48 float32 = 1.5 MB for the embedded model
    quantile: float = 0.95
    coreset_seed: int = 0

    def __post_init__(self) -> None:
        if min(self.scenes, self.calib_scenes, self.frame_stride, self.size) < 1:
            raise ValueError("scenes, calib_scenes, frame_stride and size must be >= 1")
        if not 0.5 <= self.quantile < 1.0:
            raise ValueError(f"quantile must be in [0.5, 1), got {self.quantile}")
        if self.seed <= self.calib_seed < self.seed + self.scenes or self.calib_seed <= self.seed < self.calib_seed + self.calib_scenes:
            raise ValueError("bank and calibration scene seeds must not overlap")


def clean_frames(seed: int, scenes: int, stride: int) -> np.ndarray:
    """-> F,H,W,3 uint8: per scene the first frame and every `stride`-th frame of one sampled plan."""
    from sim.plans import sample_plans
    from sim.simulator import Simulator

    frames = []
    for s in range(seed, seed + scenes):
        sim = Simulator.from_seed(s)
        obs = sim.reset()
        plans, _ = sample_plans(sim.scene.layout, 1, np.random.default_rng(s + 1), horizon=HORIZON, start=obs.proprio[:3])
        rollout = sim.rollout(plans[0])
        frames.append(obs.rgb[None])
        frames.append(rollout.rgb[stride - 1::stride])
    return np.concatenate(frames)


def encode_all(backend, frames: np.ndarray, batch: int = 64) -> np.ndarray:
    """F,H,W,3 -> F,Hp,Wp,D float32 encoder patches."""
    return np.concatenate([backend.encode_patches(frames[i:i + batch]) for i in range(0, len(frames), batch)])


def build_bank(backend, cfg: BankConfig, log=print,
               frames: Callable[[int, int, int], np.ndarray] | None = None) -> NoveltyBank:
    """frames(seed, scenes, stride) -> F,H,W,3 uint8 clean frames (default: the kitchen simulator's clean_frames)."""
    frames = frames or clean_frames
    started = time.perf_counter()
    patches = encode_all(backend, frames(cfg.seed, cfg.scenes, cfg.frame_stride))
    grid = tuple(int(v) for v in patches.shape[1:3])
    flat = patches.reshape(-1, patches.shape[-1])
    log(f"{len(flat)} patch latents ({patches.shape[0]} frames of {cfg.scenes} scenes, grid {grid}, "
        f"D {flat.shape[1]}) in {time.perf_counter() - started:.1f} s")
    keep = greedy_coreset(flat, cfg.size, cfg.coreset_seed)
    bank = flat[keep]
    log(f"coreset: {len(bank)} latents ({bank.nbytes / 2**20:.2f} MB) in {time.perf_counter() - started:.1f} s")
    calib = encode_all(backend, frames(cfg.calib_seed, cfg.calib_scenes, cfg.frame_stride))
    per_frame = nearest_distances(calib.reshape(-1, calib.shape[-1]), bank).reshape(len(calib), -1).max(1)
    threshold = float(np.quantile(per_frame, cfg.quantile))
    log(f"threshold {threshold:.4f} = q{cfg.quantile:g} of the highest patch distance of {len(calib)} clean frames")
    meta = {
        "backend": backend.name, "model": backend.model or backend.name,
        "scene_seeds": [cfg.seed, cfg.seed + cfg.scenes - 1], "calibration_scene_seeds":
            [cfg.calib_seed, cfg.calib_seed + cfg.calib_scenes - 1],
        "frames": int(patches.shape[0]), "patches": int(len(flat)), "frame_stride": cfg.frame_stride,
        "plan_horizon": HORIZON, "quantile": cfg.quantile, "coreset": "k-centre greedy", "coreset_seed": cfg.coreset_seed,
        "distractors": None,
        "built": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    return NoveltyBank(bank=bank, threshold=threshold, grid=grid, meta=meta)
