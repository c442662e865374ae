"""A PNG contact sheet of rendered scenes, to look at the simulator."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sim.distractor_spec import DistractorSpec
from sim.simulator import Simulator

UPSCALE = 4  # each 64x64 frame is shown at 256x256 (nearest neighbour)


def contact_sheet(frames: list[np.ndarray], columns: int) -> np.ndarray:
    """frames: list of H,W,3 uint8 -> one grid image (upscaled), H*rows*UPSCALE, W*cols*UPSCALE, 3."""
    h, w, _ = frames[0].shape
    rows = (len(frames) + columns - 1) // columns
    sheet = np.full((rows * (h * UPSCALE + 4), columns * (w * UPSCALE + 4), 3), 255, np.uint8)
    for i, f in enumerate(frames):
        r, c = divmod(i, columns)
        big = cv2.resize(f, (w * UPSCALE, h * UPSCALE), interpolation=cv2.INTER_NEAREST)
        y, x = r * (h * UPSCALE + 4), c * (w * UPSCALE + 4)
        sheet[y:y + h * UPSCALE, x:x + w * UPSCALE] = big
    return sheet


def preview_frames(seed: int, count: int, distractors: list[DistractorSpec] | None) -> list[np.ndarray]:
    """First frames of `count` scenes without distractors, then the same scenes with them."""
    frames = [Simulator.from_seed(seed + i).reset().rgb for i in range(count)]
    if distractors:
        frames += [Simulator.from_seed(seed + i, distractors).reset().rgb for i in range(count)]
    return frames


def write_preview(out: Path, seed: int = 0, count: int = 4, distractors: list[DistractorSpec] | None = None) -> Path:
    frames = preview_frames(seed, count, distractors)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), cv2.cvtColor(contact_sheet(frames, count), cv2.COLOR_RGB2BGR))
    return out
