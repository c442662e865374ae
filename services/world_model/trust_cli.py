"""`reoi train trust-region`: build the world model's trust region from its training data.

Training points are windows of T = `horizon` steps cut from the 24-step trajectories of data/train
(sim/README.md): the observation at frame s (one frame of history and its proprio -- exactly what the
gateway sends the world model), the plan a_s..a_{s+T-1}, and the true frames s+1..s+T. The error of a
point is the L2 norm of (predicted latents - encoder latents of the true frames) over T,P,D. The
threshold is the `percentile`-th percentile of the training errors. See
services/world_model/trust_region.py for the embedding and the growth rule. Writes
`<out>/trust_region.safetensors` + `trust_region.json`, beside a copy of the checkpoint's files, so `<out>`
is a whole checkpoint folder (REOI_WORLD_MODEL_CHECKPOINT=<out>). `--out` defaults to a new
`out/train/trust-region-<timestamp>/`; `--out checkpoints/world_model` (= --checkpoint) stores the region
in the shipped checkpoint, on purpose only.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from shared.checkpoints import default_train_dir
from shared.settings import REPO_ROOT

DEFAULT_DATA = REPO_ROOT / "data" / "train"
DEFAULT_CHECKPOINT = REPO_ROOT / "checkpoints" / "world_model"
HORIZON = 8            # T of a window (the benchmark's plan length)
WINDOWS_PER_EPISODE = 4
THRESHOLD_PERCENTILE = 50.0
BATCH = 64


def window_starts(steps: int, horizon: int, per_episode: int, episodes: int, rng: np.random.Generator) -> np.ndarray:
    """-> episodes*per_episode,2 (episode, start frame s), s uniform in 0..steps-horizon without repeats."""
    starts = [np.sort(rng.choice(steps - horizon + 1, size=min(per_episode, steps - horizon + 1), replace=False))
              for _ in range(episodes)]
    return np.array([(e, s) for e, row in enumerate(starts) for s in row], dtype=np.int64)


def window_errors(runtime, data: dict, windows: np.ndarray, horizon: int, progress: bool = True) -> dict[str, np.ndarray]:
    """-> dict(errors: N, obs_latent: N,P,D float32, plans: N,T,4) for windows: N,2 (episode, start)."""
    import torch
    from tqdm import tqdm

    model = runtime.model
    errors, latents, plans = [], [], []
    for i in tqdm(range(0, len(windows), BATCH), desc="trust-region points", disable=not progress):
        ep, s = windows[i : i + BATCH, 0], windows[i : i + BATCH, 1]
        steps = s[:, None] + np.arange(horizon + 1)[None]                        # B,T+1 frames s..s+T
        obs = data["obs"][ep[:, None], steps]                                    # B,T+1,H,W,3
        act = data["actions"][ep[:, None], steps[:, :-1]]                        # B,T,4
        prop = data["proprio"][ep, s]                                            # B,4
        with torch.inference_mode():
            x = torch.from_numpy(obs).to(runtime.device).movedim(-1, -3).float() / 127.5 - 1
            true = model.encode(x[:, 1:])                                        # B,T,P,D
            vis, prop_emb, hist, last = model.history_inputs(x[:, :1], torch.from_numpy(prop))
            act_emb = torch.cat([hist, model.embed_actions(torch.from_numpy(act), last[:, None, :3])], 1)
            _, _, pred, _ = model.unroll(vis, prop_emb, act_emb)
        errors.append((pred - true).flatten(1).norm(dim=1).numpy())
        latents.append(vis[:, -1].numpy().astype(np.float32))
        plans.append(act)
    return {"errors": np.concatenate(errors), "obs_latent": np.concatenate(latents), "plans": np.concatenate(plans)}


def build_trust_region(checkpoint: Path, data_dir: Path, horizon: int = HORIZON, per_episode: int = WINDOWS_PER_EPISODE,
                       percentile: float = THRESHOLD_PERCENTILE, seed: int = 0, threads: int = 2, progress: bool = True):
    """Fit and return the TrustRegion of the checkpoint on data_dir (not saved)."""
    from services.world_model.model.runtime import WorldModelRuntime
    from services.world_model.trust_region import fit_embedding, fit_trust_region
    from sim.dataset import load_dataset

    runtime = WorldModelRuntime.from_checkpoint(checkpoint, threads=threads)
    data = load_dataset(data_dir)
    n_ep, steps = data["actions"].shape[:2]
    windows = window_starts(steps, horizon, per_episode, n_ep, np.random.default_rng(seed))
    pts = window_errors(runtime, data, windows, horizon, progress)
    emb = fit_embedding(pts["obs_latent"], pts["plans"])
    z = emb.embed(pts["obs_latent"], pts["plans"])
    threshold = float(np.percentile(pts["errors"], percentile))
    region = fit_trust_region(z, pts["errors"], threshold, embedding=emb)
    e = pts["errors"]
    region.info = {"data": str(data_dir), "windows": int(len(windows)), "horizon": horizon,
                   "threshold_percentile": percentile, "seed": seed,
                   "train_error": {"min": float(e.min()), "median": float(np.median(e)), "max": float(e.max())}}
    return region


def build_trust_region_command(
    checkpoint: Path = typer.Option(DEFAULT_CHECKPOINT, help="world-model checkpoint folder whose region is built"),
    out: Optional[Path] = typer.Option(None, help="folder for the checkpoint's files + the region (default: a new "
                                                  "out/train/trust-region-<timestamp>/; give the --checkpoint folder "
                                                  "on purpose to store the region in it)"),
    data: Path = typer.Option(DEFAULT_DATA, help="training set (reoi-trajectories/1)"),
    horizon: int = typer.Option(HORIZON, help="plan steps T of a window"),
    windows: int = typer.Option(WINDOWS_PER_EPISODE, help="windows per training episode"),
    percentile: float = typer.Option(THRESHOLD_PERCENTILE, help="error threshold = this percentile of training errors"),
    seed: int = typer.Option(0, help="seed of the training windows drawn per episode"),
    threads: int = typer.Option(2, help="torch intra-op threads"),
    check_scenes: int = typer.Option(20, help="then check in-region rates on this many scenes with/without distractors"),
    distractors: Path = typer.Option(REPO_ROOT / "sim" / "distractors" / "default.json", help="for the check"),
    progress: bool = typer.Option(True, help="show a progress bar"),
) -> None:
    """Build the world model's trust region (Knuth et al. 2021) and store it beside (a copy of) the checkpoint."""
    from rich.console import Console
    from rich.table import Table

    from services.world_model.trust_region import save_trust_region

    start = time.perf_counter()
    region = build_trust_region(checkpoint, data, horizon, windows, percentile, seed, threads, progress)
    out = out if out is not None else default_train_dir("trust-region")
    if out.resolve() != checkpoint.resolve():
        out.mkdir(parents=True, exist_ok=True)
        for f in checkpoint.iterdir():
            if f.is_file() and not f.name.startswith("trust_region."):
                shutil.copy2(f, out / f.name)
    paths = save_trust_region(region, out)
    table = Table(title=f"trust region ({time.perf_counter() - start:.0f} s, {len(region.points)} kept points)")
    for col in ("radius r", "Lipschitz L", "pairs"):
        table.add_column(col, justify="right")
    for h in region.history:
        table.add_row(f"{h.radius:.3f}", f"{h.lipschitz:.3f}", str(h.pairs))
    console = Console()
    console.print(table)
    console.print(f"threshold {region.threshold:.2f} (p{percentile:g} of training errors), r = {region.radius:.3f}, "
                  f"L = {region.lipschitz:.3f}, e_T = {region.max_error:.2f}, bound eps = L*b_T + e_T = "
                  f"{region.error_bound:.2f}  ->  {paths[0]}, {paths[1]}")
    if check_scenes > 0:
        from services.world_model.model.runtime import WorldModelRuntime
        from sim.bench.trust_check import in_region_rates

        rates = in_region_rates(WorldModelRuntime.from_checkpoint(checkpoint, threads=threads), region, distractors,
                                scenes=check_scenes, horizon=horizon)
        for name, r in rates.items():
            console.print(f"{name:>16}: in region {r['in_region_rate']:.3f} of {r['pairs']} (observation, plan) pairs, "
                          f"mean distance {r['mean_distance']:.3f} (r = {region.radius:.3f}), "
                          f"observation-block distance {r['mean_obs_distance']:.3f} (within r: {r['obs_in_region_rate']:.2f})")
