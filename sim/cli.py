"""`reoi sim ...` commands (owned by the simulator)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(no_args_is_help=True)


@app.command()
def generate(
    out: Path = typer.Option(..., help="output directory (manifest.json + shard_XXX.npz)"),
    demos: int = typer.Option(200, help="scripted demonstrations (kind 0)"),
    explore: int = typer.Option(300, help="random exploration trajectories (kind 1)"),
    steps: int = typer.Option(24, help="actions per trajectory (T); T+1 frames"),
    seed: int = typer.Option(0, help="master seed (scene seeds are drawn from it)"),
    shard_size: int = typer.Option(100, help="episodes per shard"),
    with_gt: bool = typer.Option(False, "--with-gt", help="also store depth and instance maps"),
    distractors: Optional[Path] = typer.Option(None, help="distractor JSON file (evaluation sets only)"),
    plan_paced: float = typer.Option(0.5, min=0.0, max=1.0, help="share of demos that move at the candidate plans' "
                                     "pace (one keypoint per step), then explore"),
    demo_modes: Optional[str] = typer.Option(None, help="comma-separated demo modes to draw from (sim.plans.DEMO_MODES, "
                                             "e.g. miss_grasp,retry_grasp,drop_early); default: all"),
) -> None:
    """Generate a trajectory dataset (the world-model training format, see sim/README.md)."""
    import time

    from tqdm import tqdm

    from sim.dataset import write_dataset
    from sim.distractor_spec import load_distractors
    from sim.plans import modes_by_name

    specs = load_distractors(distractors) if distractors else None
    modes = [m.strip() for m in demo_modes.split(",") if m.strip()] if demo_modes is not None else None
    if modes is not None:
        try:
            modes_by_name(modes)
        except ValueError as exc:
            raise typer.BadParameter(str(exc), param_hint="--demo-modes") from exc
    started = time.perf_counter()
    with tqdm(total=demos + explore, unit="ep", desc=f"generate {out}") as bar:
        manifest = write_dataset(out, demos, explore, steps=steps, seed=seed, shard_size=shard_size, with_gt=with_gt,
                                 distractors=specs, distractor_file=str(distractors) if distractors else None,
                                 on_episode=bar.update, plan_paced_fraction=plan_paced,
                                 demo_modes=modes)
    typer.echo(f"wrote {manifest.episodes} episodes x {steps} steps in {len(manifest.shards)} shards to {out} "
               f"({time.perf_counter() - started:.1f} s)")


@app.command()
def preview(
    out: Path = typer.Option(Path("out/sim_preview.png"), help="PNG contact sheet to write"),
    distractors: Optional[Path] = typer.Option(None, help="distractor JSON file (default: the shipped default.json)"),
    seed: int = typer.Option(0, help="first scene seed"),
    count: int = typer.Option(4, help="scenes per row"),
) -> None:
    """Render scenes without (top row) and with (bottom row) novel distractors."""
    from sim.distractor_spec import DEFAULT_FILE, load_distractors
    from sim.preview import write_preview

    specs = load_distractors(distractors or DEFAULT_FILE)
    typer.echo(f"wrote {write_preview(out, seed=seed, count=count, distractors=specs)}")


@app.command("check-distractors")
def check_distractors(path: Path = typer.Argument(..., help="distractor JSON file")) -> None:
    """Validate a distractor file; exits non-zero naming the bad entry and field."""
    from sim.distractor_spec import DistractorFileError, load_distractors

    try:
        specs = load_distractors(path)
    except DistractorFileError as err:
        typer.echo(str(err), err=True)
        raise typer.Exit(1)
    typer.echo(f"{path}: {len(specs)} distractors: {', '.join(s.name for s in specs)}")


@app.command("distractors")
def distractors_command(
    seed: int = typer.Option(..., min=0, help="generator seed: < 1000 calibration sets, >= 1000 report sets "
                             "(protocol: sim/README.md)"),
    count: int = typer.Option(6, min=1, help="distractor entries in the file"),
    out: Path = typer.Option(..., help="distractor JSON file to write"),
) -> None:
    """Write a procedurally generated distractor file (shapes, sizes, colours near known ones, patterns)."""
    from sim.generator import dumps_distractors, generate_distractors, is_report_seed

    data = generate_distractors(seed, count)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dumps_distractors(data))
    role = "report set: never tune on it" if is_report_seed(seed) else "calibration set"
    typer.echo(f"wrote {count} distractors (seed {seed}, {role}) to {out}: "
               + ", ".join(d["name"] for d in data["distractors"]))


# The evaluation lives with the world model (it needs torch); its module imports torch lazily.
from services.world_model.evaluate import eval_world_model  # noqa: E402

app.command("eval-world-model")(eval_world_model)


@app.command("push-generate")
def push_generate(
    out: Path = typer.Option(..., help="output directory (manifest.json + shard_XXX.npz, push shapes: 96x96, 2-d)"),
    demos: int = typer.Option(1500, help="scripted pushes and bench-sampler plans (kind 0)"),
    explore: int = typer.Option(700, help="random waypoint trajectories (kind 1)"),
    steps: int = typer.Option(12, help="actions per trajectory (T); T+1 frames"),
    seed: int = typer.Option(0, help="master seed (scene seeds are drawn from it)"),
    plan_mode_share: float = typer.Option(0.35, min=0.0, max=1.0, help="share of the demos drawn from the bench "
                                          "sampler's plan modes (sim/push/plans.py MODES) instead of scripted pushes"),
) -> None:
    """Write a push training dataset (sim/push/dataset.py; no distractors: those stay novel)."""
    from sim.push.dataset import write_dataset

    manifest = write_dataset(out, demos, explore, steps=steps, seed=seed, plan_mode_share=plan_mode_share)
    typer.echo(f"wrote {manifest.episodes} push episodes x {steps} steps in {len(manifest.shards)} shards to {out}")


@app.command("push-eval-world-model")
def push_eval_world_model(
    checkpoint: Path = typer.Option(Path("checkpoints/push/world_model"), help="push world-model checkpoint folder"),
    scenes: int = typer.Option(24, help="held-out scenes"),
    distractors: Path = typer.Option(Path("sim/push/distractors/default.json"), help="novel distractor file"),
    data: Optional[Path] = typer.Option(None, help="training data whose scene seeds are excluded"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="write the metrics here"),
    strip: Path = typer.Option(Path("out/push_wm_strip.png"), help="PNG strip: truth/prediction, without/with distractors"),
    threads: int = typer.Option(1, help="torch intra-op threads"),
) -> None:
    """Push world model vs the push simulator, 8 steps: SSIM per step, without and with novel distractors."""
    import json

    from sim.push.evaluate import evaluate
    from services.world_model.evaluate import save_strip

    report, arrays = evaluate(checkpoint, scenes, 8, distractors, data, threads)
    ind, wd = report["in_distribution"], report["with_distractors"]
    for t in range(8):
        typer.echo(f"step {t + 1}: SSIM {ind['ssim_by_step'][t]:.3f} in distribution, {wd['ssim_by_step'][t]:.3f} with "
                   f"distractors; distractor-region MAE {ind['distractor_region_mae_by_step'][t]:.1f} / "
                   f"{wd['distractor_region_mae_by_step'][t]:.1f}")
    typer.echo(f"block in the last frame: shown {ind['block_shown_last_frame']:.2f}, error "
               f"{ind['block_error_px_last_frame']:.1f} px (in distribution)")
    strip.parent.mkdir(parents=True, exist_ok=True)
    typer.echo(f"wrote {save_strip(arrays, strip)}")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(report, indent=2) + "\n")
        typer.echo(f"wrote {json_out}")
