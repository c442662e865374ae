"""`reoi sim eval-world-model`: world-model rollouts against the simulator on held-out scenes.

For each held-out scene seed (drawn from EVAL_MASTER_SEED, disjoint from any training manifest's seeds), one
scripted plan is rolled out by the simulator and by the world model from the same first frame, once without and
once with 1-3 novel distractors (the same scene: sim draws distractors last). `plans="demo"` (default) uses the
training data's scripted demonstrations (sim.plans.sample_demo, 24-step pacing, first `steps` actions: in
distribution); `plans="sampler"` uses the gateway's candidate sampler (sim.plans.sample_plans with horizon=steps,
whole pick-and-place in `steps` actions: faster moves than in training).
Per rollout step: SSIM/PSNR (shared.metrics) and the mean absolute error inside the distractors' pixels.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np
import typer

EVAL_MASTER_SEED = 20240917
DEFAULT_CHECKPOINT = Path("checkpoints/world_model")


def held_out_seeds(n: int, exclude: set[int]) -> list[int]:
    from sim.dataset import episode_seeds

    seeds = [int(s) for s in episode_seeds(EVAL_MASTER_SEED, 2 * n + 8) if int(s) not in exclude]
    return seeds[:n]


def _training_seeds(data: Path) -> set[int]:
    seeds: set[int] = set()
    for shard in sorted(Path(data).glob("shard_*.npz")):
        with np.load(shard, allow_pickle=False) as z:
            seeds |= {int(s) for s in z["scene_seed"]}
    return seeds


def simulate(seeds: list[int], steps: int, specs, plan_kind: str = "demo") -> dict[str, np.ndarray]:
    """-> obs0: N,2,H,W,3 (clean, distractors); proprio0: N,4; plans: N,T,4; truth: N,2,T,H,W,3; distractor_mask: N,T,H,W."""
    from sim.plans import sample_demo, sample_plans
    from sim.scene import FIRST_DISTRACTOR_ID
    from sim.simulator import Simulator

    obs0, prop0, plans, truth, masks = [], [], [], [], []
    for seed in seeds:
        clean, dist = Simulator.from_seed(seed), Simulator.from_seed(seed, specs)
        rng = np.random.default_rng([seed, 7])
        start = np.asarray(clean.scene.gripper_start)
        if plan_kind == "demo":
            plan = sample_demo(clean.scene.layout, rng, start)[0][:steps]
        elif plan_kind == "sampler":
            plan = sample_plans(clean.scene.layout, 1, rng, horizon=steps, start=start)[0][0]
        else:
            raise ValueError(f"plans must be 'demo' or 'sampler', got {plan_kind!r}")
        first_c, first_d = clean.reset(), dist.reset()
        roll_c, roll_d = clean.rollout(plan), dist.rollout(plan)
        obs0.append(np.stack([first_c.rgb, first_d.rgb]))
        prop0.append(first_c.proprio)
        plans.append(plan)
        truth.append(np.stack([roll_c.rgb, roll_d.rgb]))
        masks.append(roll_d.instances >= FIRST_DISTRACTOR_ID)
    return {"obs0": np.stack(obs0), "proprio0": np.stack(prop0), "plans": np.stack(plans).astype(np.float32),
            "truth": np.stack(truth), "distractor_mask": np.stack(masks)}


def region_mae(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> list[float]:
    """pred, truth: N,T,H,W,3 uint8; mask: N,T,H,W bool -> per-step mean |error| (0-255) over masked pixels."""
    err = np.abs(pred.astype(np.float64) - truth.astype(np.float64)).mean(-1)
    return [float(err[:, t][mask[:, t]].mean()) if mask[:, t].any() else float("nan") for t in range(err.shape[1])]


def target_tracking(pred: np.ndarray, truth: np.ndarray) -> tuple[list[float], list[float]]:
    """pred, truth: N,T,H,W,3 uint8 -> per step (share of rollouts whose prediction still shows the target
    where the truth shows it, mean centroid distance in px where both show it). Says whether the world
    model carries the pepper: a lost or left-behind pepper fails the verifier's task check."""
    from sim.bench.metrics import target_end_errors

    kept, error = [], []
    for t in range(truth.shape[1]):
        dist, _, shown = target_end_errors(pred[:, : t + 1], truth[:, : t + 1])  # judged on frame t
        kept.append(len(dist) / shown if shown else float("nan"))
        error.append(float(np.mean(dist)) if dist else float("nan"))
    return kept, error


def evaluate(checkpoint: Path, scenes: int, steps: int, distractor_file: Path, data: Optional[Path] = None,
             threads: int = 2, plans: str = "demo", substep_m: float = 0.0) -> tuple[dict, dict[str, np.ndarray]]:
    from services.world_model.model.runtime import WorldModelRuntime
    from shared.metrics import by_step, psnr, ssim
    from sim.distractor_spec import load_distractors

    rt = WorldModelRuntime.from_checkpoint(checkpoint, threads=threads)
    seeds = held_out_seeds(scenes, _training_seeds(data) if data and Path(data).exists() else set())
    sim = simulate(seeds, steps, load_distractors(distractor_file), plans)
    preds = []
    for k in range(2):  # 0: in distribution, 1: with distractors
        out = rt.rollout_numpy(sim["obs0"][:, k : k + 1], sim["plans"], proprio=sim["proprio0"], substep_m=substep_m)
        preds.append(out["frames"])
    pred = np.stack(preds, 1)  # N,2,T,H,W,3
    report: dict = {"scenes": len(seeds), "steps": steps, "plans": plans, "substep_m": substep_m, "checkpoint": str(checkpoint),
                    "distractors": str(distractor_file), "seeds": seeds}
    for k, name in enumerate(("in_distribution", "with_distractors")):
        truth, p = sim["truth"][:, k], pred[:, k]
        copy = np.broadcast_to(sim["obs0"][:, k, None], truth.shape)
        report[name] = {"ssim_by_step": by_step(ssim(p, truth)), "psnr_by_step": by_step(psnr(p, truth)),
                        "copy_first_frame_ssim_by_step": by_step(ssim(copy, truth))}
    report["with_distractors"]["distractor_region_mae_by_step"] = region_mae(pred[:, 1], sim["truth"][:, 1], sim["distractor_mask"])
    report["in_distribution"]["distractor_region_mae_by_step"] = region_mae(pred[:, 0], sim["truth"][:, 0], sim["distractor_mask"])
    kept, error = target_tracking(pred[:, 0], sim["truth"][:, 0])
    report["in_distribution"] |= {"target_kept_by_step": kept, "target_error_px_by_step": error}
    return report, {**sim, "pred": pred}


def save_strip(arrays: dict[str, np.ndarray], path: Path, rows: int = 3, scale: int = 2) -> Path:
    """Per scene four rows (truth, prediction; without then with distractors), columns: frame 0 then steps 1..T."""
    from services.world_model.train_samples import grid_png

    out_rows = []
    for i in range(min(rows, len(arrays["obs0"]))):
        for k in range(2):
            first = arrays["obs0"][i, k][None]
            out_rows += [np.concatenate([first, arrays["truth"][i, k]]), np.concatenate([first, arrays["pred"][i, k]])]
    out_rows = [np.repeat(np.repeat(r, scale, 1), scale, 2) for r in out_rows]
    return grid_png(out_rows, Path(path))


def print_table(report: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    ind, wd = report["in_distribution"], report["with_distractors"]
    table = Table(title=f"world model vs simulator: {report['scenes']} held-out scenes")
    for col in ("step", "SSIM", "SSIM +distr.", "PSNR", "PSNR +distr.", "region MAE, no distr.", "distr. MAE",
                "target kept", "target error px"):
        table.add_column(col, justify="right")
    for t in range(report["steps"]):
        table.add_row(str(t + 1), f"{ind['ssim_by_step'][t]:.3f}", f"{wd['ssim_by_step'][t]:.3f}",
                      f"{ind['psnr_by_step'][t]:.2f}", f"{wd['psnr_by_step'][t]:.2f}",
                      f"{ind['distractor_region_mae_by_step'][t]:.1f}", f"{wd['distractor_region_mae_by_step'][t]:.1f}",
                      f"{ind['target_kept_by_step'][t]:.2f}", f"{ind['target_error_px_by_step'][t]:.1f}")
    Console().print(table)


def eval_world_model(
    checkpoint: Path = typer.Option(DEFAULT_CHECKPOINT, help="world-model checkpoint folder"),
    scenes: int = typer.Option(16, help="held-out scenes"),
    steps: int = typer.Option(8, help="rollout steps per plan"),
    distractors: Path = typer.Option(Path("sim/distractors/default.json"), help="novel distractor file"),
    data: Optional[Path] = typer.Option(Path("data/train"), help="training data whose scene seeds are excluded"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="write the metrics here"),
    strip: Path = typer.Option(Path("out/wm_strip.png"), help="PNG strip: truth/prediction rows, without/with distractors"),
    threads: int = typer.Option(2, help="torch intra-op threads"),
    plans: str = typer.Option("demo", help="demo: scripted demonstrations as in training; sampler: the gateway's plan sampler"),
    substep_m: Optional[float] = typer.Option(None, min=0.0, help="longest move per model step, metres (0: one step per "
                                              "action; default: the service's REOI_WORLD_MODEL_SUBSTEP_M)"),
) -> None:
    """Compare world-model rollouts with the simulator: SSIM/PSNR per step, without and with novel distractors."""
    from shared.settings import get_settings

    sub = get_settings().world_model_substep_m if substep_m is None else substep_m
    report, arrays = evaluate(checkpoint, scenes, steps, distractors, data, threads, plans, sub)
    print_table(report)
    ind, wd = report["in_distribution"]["ssim_by_step"][-1], report["with_distractors"]["ssim_by_step"][-1]
    typer.echo(f"step {steps}: SSIM {ind:.3f} in distribution, {wd:.3f} with distractors ({wd - ind:+.3f})")
    if wd >= ind:
        typer.echo("WARNING: predictions with novel distractors did NOT degrade (SSIM)", err=True)
    typer.echo(f"wrote {save_strip(arrays, strip)}")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(report, indent=2) + "\n")
        typer.echo(f"wrote {json_out}")
