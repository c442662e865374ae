"""`reoi train depth`: the depth service's training command (added to the train sub-app in reoi/cli.py)."""

from __future__ import annotations

from pathlib import Path

import typer

from shared.settings import REPO_ROOT

DEFAULT_OUT = REPO_ROOT / "checkpoints" / "depth"


def train_depth_command(
    out: Path = typer.Option(DEFAULT_OUT, help="checkpoint folder to write"),
    minutes: float = typer.Option(10.0, help="optimisation time budget (rendering not included)"),
    steps: int = typer.Option(None, help="optional step cap"),
    scenes: int = typer.Option(700, help="training scenes (random layouts and random novel objects)"),
    poses: int = typer.Option(16, help="robot poses rendered per scene"),
    batch_size: int = typer.Option(32),
    lr: float = typer.Option(2e-3),
    threads: int = typer.Option(2, help="torch threads (the cores are shared)"),
    seed: int = typer.Option(0),
    progress: bool = typer.Option(True, help="show progress bars"),
) -> None:
    """Train the embedded depth U-Net on simulator renders and write a safetensors checkpoint."""
    from shared.logs import configure_logging

    from services.depth.train import TrainConfig, train_depth

    configure_logging("depth-train")
    cfg = TrainConfig(n_scenes=scenes, poses_per_scene=poses, batch_size=batch_size, lr=lr, minutes=minutes,
                      steps=steps, threads=threads, seed=seed)
    meta = train_depth(out, cfg, progress=progress)
    typer.echo(f"wrote {out}: {meta['steps']} steps, val MAE {meta['val']['mae_m']:.4f} m, "
               f"AbsRel {meta['val']['absrel']:.4f}")
