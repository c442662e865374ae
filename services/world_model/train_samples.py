"""Training-time reconstruction PNGs and a quick held-out rollout metric."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from PIL import Image

from services.world_model.model.world_model import WorldModel
from services.world_model.train_data import Episodes, WindowSampler
from shared.metrics import by_step, ssim


def to_uint8(images: torch.Tensor) -> np.ndarray:
    """...,3,H,W in [-1,1] -> ...,H,W,3 uint8."""
    return ((images.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8).movedim(-3, -1).numpy()


def grid_png(rows: list[np.ndarray], path: Path, pad: int = 2) -> Path:
    """rows: list of T,H,W,3 uint8 (shorter rows are left-aligned on black) -> PNG at `path`."""
    t = max(len(r) for r in rows)
    h, w = rows[0].shape[1:3]
    canvas = np.zeros((len(rows) * (h + pad) + pad, t * (w + pad) + pad, 3), np.uint8)
    for i, row in enumerate(rows):
        for j, img in enumerate(row):
            y, x = pad + i * (h + pad), pad + j * (w + pad)
            canvas[y : y + h, x : x + w] = img
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(canvas).save(path)
    return path


@torch.inference_mode()
def save_samples(model: WorldModel, sampler: WindowSampler, n: int, path: Path) -> Path:
    """Per sample, three rows: true frames, reconstructions, teacher-forced/unrolled predictions (from frame 1).

    Uses its own fixed RNG so samples are comparable across steps and training's RNG is untouched.
    """
    was_training = model.training
    model.eval()
    batch = sampler.sample(n, np.random.default_rng(12345))
    frames = torch.from_numpy(batch["obs"]).movedim(-1, -3).float() / 127.5 - 1
    z = model.encode(frames)
    pe = model.proprio_encoder(model.norm_proprio(torch.from_numpy(batch["proprio"])))
    ae = model.embed_actions(torch.from_numpy(batch["actions"]), torch.from_numpy(batch["proprio"][:, :1, :3]))
    h = model.cfg.num_hist
    first_v, _, vis, _ = model.unroll(z[:, :h], pe[:, :h], ae)
    pred = to_uint8(model.decode(torch.cat([first_v[:, :-1], vis], 1)))
    recon = to_uint8(model.decode(z))
    rows = []
    for i in range(n):
        rows += [batch["obs"][i], recon[i], np.concatenate([np.zeros_like(pred[i, :1]), pred[i]])]
    model.train(was_training)
    return grid_png(rows, path)


@torch.inference_mode()
def val_ssim_by_step(model: WorldModel, eps: Episodes, steps: int, n: int, chunk: int = 16) -> list[float]:
    """Rolls out the first n episodes' actions from their frame 0 (single-frame history) -> mean SSIM per step."""
    was_training = model.training
    model.eval()
    n, steps = min(n, len(eps)), min(steps, eps.horizon)
    vals = []
    for s in range(0, n, chunk):
        obs = torch.from_numpy(eps.obs[s : s + chunk, :1]).movedim(-1, -3).float() / 127.5 - 1
        out = model.rollout(obs, torch.from_numpy(eps.proprio[s : s + chunk, 0]).float(),
                            torch.from_numpy(eps.actions[s : s + chunk, :steps]).float())
        vals.append(ssim(out["frames"].numpy(), eps.obs[s : s + chunk, 1 : steps + 1]))
    model.train(was_training)
    return by_step(np.concatenate(vals))
