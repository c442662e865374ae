"""`train_depth`: render simulator scenes (random novel objects, robot poses everywhere), fit the U-Net.

Loss on log-depth (so errors are relative): a weighted L1 (object and robot pixels count
OBJECT_WEIGHT times the room's, robot pixels `robot_weight` times; they are what compositing orders
and the verifier's contact test compares) plus an L1 on the log-depth's image gradients (sharp,
correctly placed occlusion edges). Time-budgeted: the cosine learning-rate schedule runs over
whichever ends first, `steps` or `minutes`. `init_from` continues from a checkpoint (a fine-tune:
same network config, new renders from `seed`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from services.depth.data import NEAR_FRACTION, empty_scene_depth, render_dataset
from services.depth.model.config import DepthNetConfig
from sim.scene import ROBOT_ID

log = logging.getLogger("reoi.depth.train")

OBJECT_WEIGHT = 4.0
GRADIENT_WEIGHT = 0.5
VAL_SEED_OFFSET = 10_000   # validation scenes use seed + this (disjoint from the training scenes)


@dataclass
class TrainConfig:
    n_scenes: int = 500
    poses_per_scene: int = 16
    val_scenes: int = 40
    batch_size: int = 16
    lr: float = 2e-3
    weight_decay: float = 1e-4
    minutes: float = 10.0          # wall-clock budget for the optimisation (rendering not included)
    steps: int | None = None       # optional step cap
    threads: int = 1
    seed: int = 0
    robot_weight: float = OBJECT_WEIGHT   # loss weight of robot pixels (other objects: OBJECT_WEIGHT)
    near_fraction: float = NEAR_FRACTION  # share of gripper poses placed next to a distractor
    init_from: Path | None = None         # checkpoint folder to continue from (its network config is kept)
    net: DepthNetConfig = field(default_factory=DepthNetConfig)


def depth_loss(pred_log, true_log, weight):
    """pred_log, true_log, weight: N,H,W -> scalar (weighted L1 + gradient L1)."""
    l1 = (weight * (pred_log - true_log).abs()).sum() / weight.sum()
    diff = pred_log - true_log
    gx = (diff[:, :, 1:] - diff[:, :, :-1]).abs().mean()
    gy = (diff[:, 1:, :] - diff[:, :-1, :]).abs().mean()
    return l1 + GRADIENT_WEIGHT * (gx + gy)


def _tensors(renders, prior_log, robot_weight: float = OBJECT_WEIGHT):
    import torch

    x = torch.from_numpy(renders.rgb).permute(0, 3, 1, 2).contiguous()              # N,3,H,W uint8
    log_depth = torch.from_numpy(np.log(renders.depth)).float() - prior_log          # N,H,W offsets
    weight = np.where(renders.instances > 0, OBJECT_WEIGHT, 1.0)
    weight[renders.instances == ROBOT_ID] = robot_weight
    return x, log_depth, torch.from_numpy(weight.astype(np.float32))


def validate(net, renders) -> dict:
    """MAE (m) and AbsRel of `net` on `renders`, overall, on object/robot pixels, and on the robot alone."""
    import torch

    with torch.inference_mode():
        pred = np.concatenate([net.predict(torch.from_numpy(renders.rgb[i:i + 64])).numpy()
                               for i in range(0, len(renders), 64)])
    err = np.abs(pred - renders.depth)
    objects = renders.instances > 0
    return {"mae_m": float(err.mean()), "absrel": float((err / renders.depth).mean()),
            "object_mae_m": float(err[objects].mean()), "object_absrel": float((err / renders.depth)[objects].mean()),
            "robot_mae_m": float(err[renders.instances == ROBOT_ID].mean())}


def train_depth(out: Path, cfg: TrainConfig | None = None, progress: bool = True) -> dict:
    """Renders the data, trains, writes `out/model.safetensors`, `config.json`, `meta.json`; returns meta."""
    import torch
    from tqdm import tqdm

    from services.depth.augment import augment
    from services.depth.model.checkpoint import load_checkpoint, read_meta, save_checkpoint
    from services.depth.model.network import DepthUNet, count_parameters

    cfg = cfg or TrainConfig()
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)

    start = time.perf_counter()
    n_train = cfg.n_scenes * cfg.poses_per_scene
    with tqdm(total=n_train, desc="render", unit="img", disable=not progress) as bar:
        train = render_dataset(cfg.n_scenes, cfg.poses_per_scene, cfg.seed, progress=bar.update,
                               near_fraction=cfg.near_fraction)
    val = render_dataset(cfg.val_scenes, cfg.poses_per_scene, cfg.seed + VAL_SEED_OFFSET)
    render_s = time.perf_counter() - start
    log.info("rendered %d train / %d val images in %.0fs", len(train), len(val), render_s)

    init_meta = None
    if cfg.init_from is not None:
        net = load_checkpoint(cfg.init_from).train()   # weights, prior and network config of that checkpoint
        init_meta = read_meta(cfg.init_from)           # read now: `out` may be the same folder
        cfg = replace(cfg, net=net.cfg)
        log.info("continuing from %s", cfg.init_from)
    else:
        net = DepthUNet(cfg.net)
        net.set_prior(torch.from_numpy(empty_scene_depth()))
    log.info("DepthUNet %s: %d parameters", cfg.net.widths, count_parameters(net))
    x_all, logd_all, w_all = _tensors(train, net.prior_log, cfg.robot_weight)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    budget = cfg.minutes * 60
    t0 = time.perf_counter()
    step, loss_avg = 0, None
    bar = tqdm(total=cfg.steps, desc="train", unit="step", disable=not progress)
    while True:
        done = (time.perf_counter() - t0) / budget
        if cfg.steps is not None:
            done = max(done, step / cfg.steps)
        if done >= 1:
            break
        for group in opt.param_groups:
            group["lr"] = cfg.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * done))) * min(1.0, (step + 1) / 50)
        idx = torch.randint(0, len(x_all), (cfg.batch_size,), generator=gen)
        x, logd, w = augment(x_all[idx].float() / 255.0, logd_all[idx], w_all[idx], gen)
        loss = depth_loss(net.forward_log(x), logd, w)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        step += 1
        value = loss.item()
        loss_avg = value if loss_avg is None else 0.98 * loss_avg + 0.02 * value
        bar.update(1)
        bar.set_postfix(loss=f"{loss_avg:.4f}")
        if step % 100 == 0:
            log.info("step %d loss %.4f lr %.2e", step, loss_avg, opt.param_groups[0]["lr"])
    bar.close()
    train_s = time.perf_counter() - t0
    net.eval()
    metrics = validate(net, val)
    log.info("val: %s", {k: round(v, 4) for k, v in metrics.items()})
    meta = {
        "steps": step, "train_images": len(train), "val_images": len(val), "render_s": round(render_s, 1),
        "train_s": round(train_s, 1), "threads": cfg.threads, "parameters": count_parameters(net),
        "val": metrics,
        "config": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items() if k != "net"},
    }
    if init_meta is not None:
        meta["init_from_meta"] = init_meta   # the chain of trainings this checkpoint continues
    save_checkpoint(net, out, meta=meta)
    log.info("wrote %s", out)
    return meta
