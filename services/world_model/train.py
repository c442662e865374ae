"""Training loop for the embedded world model (`reoi train world-model`).

Losses per window of L = num_hist + K frames (see train_data.WindowSampler):
  latent: MSE(predicted next-frame latents, stop-grad encoder latents) over the teacher-forced window and the
          K-1 further autoregressive steps (DINO-WM's loss, plus the multi-step unroll), + proprio-embedding MSE;
  recon:  pixel loss of decode(encode(frame)) against the frame;
  pred_pixel: pixel loss of decode(predicted latents) against the true next frames (what keeps rollouts sharp);
  proprio heads: small MSE terms for the proprio decoder / estimator (inference conveniences);
  motion, target (optional): the decoded predictions' error where the arm moves / where the pepper is.
Pixel loss = MSE on [-1,1] + ssim_weight * (1 - SSIM).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from services.world_model.model.checkpoint import load_checkpoint, save_checkpoint
from services.world_model.model.losses import motion_loss, pixel_loss, target_loss
from services.world_model.model.config import WorldModelConfig
from services.world_model.model.world_model import WorldModel, count_parameters
from services.world_model.train_config import RunConfig, TrainConfig
from services.world_model.train_data import Episodes, WindowSampler, compute_norm_stats, load_episodes
from services.world_model.train_samples import save_samples, val_ssim_by_step
from services.world_model.train_state import has_state, load_state, save_state

RUN_CONFIG_FILE = "run_config.json"
LOG_FILE = "log.jsonl"
CHECKPOINT_DIR = "checkpoint"


def to_images(obs: np.ndarray) -> torch.Tensor:
    """obs: ...,H,W,3 uint8 -> ...,3,H,W float in [-1,1]."""
    return torch.from_numpy(obs).movedim(-1, -3).float().div_(127.5).sub_(1.0)


def build_optimizer(model: WorldModel, rc: RunConfig) -> torch.optim.Optimizer:
    t = rc.train
    groups = {"encoder": t.encoder_lr, "decoder": t.decoder_lr, "predictor": t.predictor_lr}
    params = [{"params": list(getattr(model, name).parameters()), "lr": lr, "base_lr": lr, "name": name}
              for name, lr in groups.items()]
    rest = [p for n, p in model.named_parameters() if n.split(".")[0] not in groups]
    params.append({"params": rest, "lr": t.action_encoder_lr, "base_lr": t.action_encoder_lr, "name": "action_proprio"})
    return torch.optim.AdamW(params, weight_decay=t.weight_decay)


def compute_losses(model: WorldModel, batch: dict[str, np.ndarray], rc: RunConfig) -> tuple[torch.Tensor, dict[str, float]]:
    t, n = rc.train, model.cfg.num_hist
    frames = to_images(batch["obs"])  # B,L,3,H,W
    proprio = model.norm_proprio(torch.from_numpy(batch["proprio"]))  # B,L,4
    frozen = t.freeze_encoder_after_ae and (t.ae_fraction > 0 or t.init_from is not None)
    with torch.set_grad_enabled(torch.is_grad_enabled() and not frozen):
        z = model.encode(frames)  # B,L,P,D
    pe = model.proprio_encoder(proprio)  # B,L,Dp
    ae = model.embed_actions(torch.from_numpy(batch["actions"]), torch.from_numpy(batch["proprio"][:, :1, :3]))
    first_v, first_p, vis, prop = model.unroll(z[:, :n], pe[:, :n], ae)
    pred_v = torch.cat([first_v[:, :-1], vis], 1)  # B,L-1,P,D: predictions of frames 1..L-1
    pred_p = torch.cat([first_p[:, :-1], prop], 1)
    pick = torch.randperm(z.shape[1])[: t.recon_frames]
    # decoding is most of a step's cost: the pixel losses see `pred_pixel_frames` of the L-1 predictions
    sel = torch.randperm(pred_v.shape[1])[: t.pred_pixel_frames] if t.pred_pixel_frames else torch.arange(pred_v.shape[1])
    target, previous = frames[:, 1:][:, sel], frames[:, :-1][:, sel]
    parts = {
        "latent": F.mse_loss(pred_v, z[:, 1:].detach()),
        "proprio": F.mse_loss(pred_p, pe[:, 1:].detach()) + F.mse_loss(model.proprio_decoder(pred_p), proprio[:, 1:])
        + F.mse_loss(model.proprio_head(z.detach()), proprio),
        "recon": pixel_loss(model.decode(z[:, pick]), frames[:, pick], t.ssim_weight),
        "pred_pixel": pixel_loss(decoded := model.decode(pred_v[:, sel]), target, t.ssim_weight),
    }
    if t.w_motion > 0:  # where the arm moved: the few pixels a plain pixel loss underweights
        parts["motion"] = motion_loss(decoded.flatten(0, 1), target.flatten(0, 1), previous.flatten(0, 1),
                                      with_predicted=t.motion_with_predicted)
    if t.w_target > 0:  # the task object (a few pixels) wherever it is or is drawn
        parts["target"] = target_loss(decoded.flatten(0, 1), target.flatten(0, 1), t.target_channel, t.target_margin)
    loss = (t.w_latent * parts["latent"] + t.w_proprio * parts["proprio"] + t.w_recon * parts["recon"]
            + t.w_pred_pixel * parts["pred_pixel"] + t.w_motion * parts.get("motion", 0.0)
            + t.w_target * parts.get("target", 0.0))
    return loss, {k: float(v.detach()) for k, v in parts.items()}


def autoencoder_loss(model: WorldModel, eps: Episodes, n: int, rc: RunConfig,
                     rng: np.random.Generator) -> tuple[torch.Tensor, dict[str, float]]:
    """Warm-up phase (our stand-in for a pretrained encoder): reconstruct n random single frames."""
    ep, fr = rng.integers(0, len(eps), n), rng.integers(0, eps.horizon + 1, n)
    frames = to_images(eps.obs[ep, fr][:, None])  # n,1,3,H,W
    loss = pixel_loss(model.decode(model.encode(frames)), frames, rc.train.ssim_weight)
    return loss, {"recon": float(loss.detach())}


def lr_factor(progress: float, step: int, warmup: int, min_ratio: float) -> float:
    """Linear warmup over `warmup` steps, then cosine from 1 to min_ratio as progress goes 0 -> 1."""
    warm = min(1.0, (step + 1) / max(1, warmup))
    cos = min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))
    return warm * cos


def _progress_fraction(t: TrainConfig, progress: dict, spe: int) -> float:
    frac = [progress["step"] / (t.epochs * spe)] if t.epochs is not None else []
    frac += [progress["elapsed_s"] / (t.minutes * 60)] if t.minutes is not None else []
    return max(frac)


def _run_config(out: Path, rc: RunConfig, resume: bool) -> RunConfig:
    """On resume the run's saved config wins; only the budget (epochs/minutes) and threads come from the caller."""
    if not (resume and has_state(out)):
        return rc
    saved = json.loads((out / RUN_CONFIG_FILE).read_text())
    saved["train"].update(epochs=rc.train.epochs, minutes=rc.train.minutes, threads=rc.train.threads)
    return RunConfig.from_dict(saved)


def train(data: Path | list[Path], out: Path, rc: RunConfig, resume: bool = False, val: Path | None = None,
          log: Callable[[str], None] = print) -> dict:
    """Trains into run folder `out` (state/, checkpoint/, samples/, log.jsonl) on one dataset folder or several
    (concatenated); returns the last epoch's record."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    resuming = resume and has_state(out)
    rc = _run_config(out, rc, resume)
    t = rc.train
    torch.set_num_threads(t.threads)
    torch.manual_seed(t.seed)
    rng = np.random.default_rng(t.seed)
    eps = load_episodes(data)
    val_eps: Episodes | None = load_episodes(val) if val is not None and Path(val).exists() else None
    if not resuming and t.init_from is not None:  # fine-tune: the checkpoint's model config, norm stats included
        base = load_checkpoint(Path(t.init_from))
        rc.model = WorldModelConfig.from_dict({**base.cfg.to_dict(), **t.init_overrides})
        log(f"fine-tuning from {t.init_from} (its model config and normalisation, the given model section is "
            f"unused; overrides: {t.init_overrides or 'none'})")
    elif not resuming:
        rc.model.norm = compute_norm_stats(eps)
        if rc.model.camera_projection == "sim" or rc.model.robot_base == "sim":  # the data's calibrated camera
            from sim.calibration import sim_camera_projection

            rc.model.camera_projection, rc.model.robot_base = sim_camera_projection(rc.model.image_size)
    (out / RUN_CONFIG_FILE).write_text(json.dumps(rc.to_dict(), indent=2) + "\n")
    model = WorldModel(rc.model)
    opt = build_optimizer(model, rc)
    progress = {"epoch": 0, "step": 0, "elapsed_s": 0.0}
    if not resuming and t.init_from is not None:
        grown = load_grown(model, base.state_dict())
        if grown:
            log(f"new inputs start at zero weight in: {', '.join(grown)}")
    if resuming:
        progress = load_state(out, model, opt, rng)
        log(f"resumed from {out} at epoch {progress['epoch']} step {progress['step']}")
    sampler = WindowSampler(eps, rc.model.num_hist, t.rollout_steps, t.p_pad, t.p_infer, t.p_motion, t.p_event)
    spe = t.steps_per_epoch or max(1, sampler.windows_per_epoch // t.batch_size)
    log(f"world model: {count_parameters(model):,} parameters; {len(eps)} episodes; {spe} steps/epoch")
    record: dict = {}
    while not _finished(t, progress):
        model.train()
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        done, factor = 0, 0.0
        bar = tqdm(range(spe), desc=f"epoch {progress['epoch'] + 1}", leave=False, dynamic_ncols=True)
        for _ in bar:
            start = time.perf_counter()
            factor = lr_factor(_progress_fraction(t, progress, spe), progress["step"], t.warmup_steps, t.min_lr_ratio)
            for g in opt.param_groups:
                g["lr"] = g["base_lr"] * factor
            if t.init_from is None and _progress_fraction(t, progress, spe) < t.ae_fraction:
                loss, parts = autoencoder_loss(model, eps, t.ae_batch_frames, rc, rng)
            else:
                loss, parts = compute_losses(model, sampler.sample(t.batch_size, rng), rc)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), t.grad_clip)
            opt.step()
            progress["step"] += 1
            progress["elapsed_s"] += time.perf_counter() - start
            done += 1
            for k, v in {"loss": float(loss.detach()), **parts}.items():
                sums[k] = sums.get(k, 0.0) + v
                counts[k] = counts.get(k, 0) + 1
            bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
            if t.reconstruct_every_x_batch and progress["step"] % t.reconstruct_every_x_batch == 0:
                save_samples(model, sampler, t.num_reconstruct_samples, out / "samples" / f"step_{progress['step']:06d}.png")
            if t.minutes is not None and progress["elapsed_s"] >= t.minutes * 60:
                break
        progress["epoch"] += 1
        record = {"epoch": progress["epoch"], "step": progress["step"], "elapsed_s": round(progress["elapsed_s"], 1),
                  "lr_factor": round(factor, 4), **{k: round(v / counts[k], 5) for k, v in sums.items()}}
        if val_eps is not None and t.val_episodes:
            start = time.perf_counter()
            record["val_ssim_by_step"] = [round(v, 4) for v in val_ssim_by_step(model, val_eps, t.val_steps, t.val_episodes)]
            progress["elapsed_s"] += time.perf_counter() - start  # the budget counts evaluation time too
        with open(out / LOG_FILE, "a") as f:
            f.write(json.dumps(record) + "\n")
        log(" ".join(f"{k}={v}" for k, v in record.items()))
        if progress["epoch"] % t.save_every_x_epoch == 0 or _finished(t, progress):
            save_state(out, model, opt, progress, rng)
            save_checkpoint(model, out / CHECKPOINT_DIR, meta={"steps": progress["step"], "train": record, "data": str(data) if isinstance(data, (str, Path)) else [str(d) for d in data]})
    return record


def load_grown(model: torch.nn.Module, source: dict[str, torch.Tensor]) -> list[str]:
    """Copies `source` into `model`'s parameters: equal shapes as they are; a tensor whose last (input) dim
    grew keeps the old values in its leading slice and zeros in the new columns (so the grown model starts
    out computing what the old one did). Any other mismatch raises. -> names of the grown tensors."""
    target = model.state_dict()
    if set(target) != set(source):
        raise ValueError(f"checkpoint tensors differ: missing {sorted(set(target) - set(source))}, "
                         f"unexpected {sorted(set(source) - set(target))}")
    grown, merged = [], {}
    for name, new in target.items():
        old = source[name]
        if old.shape == new.shape:
            merged[name] = old
        elif old.dim() == new.dim() and old.shape[:-1] == new.shape[:-1] and old.shape[-1] < new.shape[-1]:
            merged[name] = torch.cat([old, old.new_zeros(*old.shape[:-1], new.shape[-1] - old.shape[-1])], -1)
            grown.append(name)
        else:
            raise ValueError(f"{name}: checkpoint {tuple(old.shape)} cannot initialise {tuple(new.shape)}")
    model.load_state_dict(merged)
    return grown


def _finished(t: TrainConfig, progress: dict) -> bool:
    return (t.epochs is not None and progress["epoch"] >= t.epochs) or (
        t.minutes is not None and progress["elapsed_s"] >= t.minutes * 60)
