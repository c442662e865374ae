"""The push world model's novelty bank (its encoder's memory of clean push scenes; see
services/world_model/novelty_build.py): clean frames from sim/push, never a distractor.

    python -m sim.push.novelty [CHECKPOINT]   # writes novelty_bank.{json,safetensors} into CHECKPOINT
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from sim.push import plans as P
from sim.push.simulator import PushSimulator

BANK = {"scenes": 80, "calib_scenes": 30, "size": 2000}   # a 144-patch grid: 80 scenes give ~58k patches


def clean_frames(seed: int, scenes: int, stride: int) -> np.ndarray:
    """-> F,H,W,3 uint8: per clean scene its first frame and every `stride`-th frame of one sampled plan."""
    frames = []
    for s in range(seed, seed + scenes):
        sim = PushSimulator.from_seed(s)
        plans, _ = P.sample_plans(sim.scene, 1, np.random.default_rng(s + 1), steps=8)
        frames.append(sim.observe().rgb[None])
        frames.append(sim.rollout(plans[0]).rgb[stride - 1::stride])
    return np.concatenate(frames)


def build(checkpoint: Path) -> None:
    from services.world_model.backends.embedded import EmbeddedWorldModel
    from services.world_model.novelty_build import BankConfig, build_bank

    backend = EmbeddedWorldModel(checkpoint)
    bank = build_bank(backend, BankConfig(**BANK), frames=clean_frames)
    bank.save(checkpoint)


if __name__ == "__main__":
    build(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("checkpoints/push/world_model"))
