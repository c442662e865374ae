"""`reoi train depth`: the depth service's training command (added to the train sub-app in reoi/cli.py).

Options left out keep `services.depth.train.TrainConfig`'s defaults. Without `--out` a run writes to a new
`out/train/depth-<timestamp>/`, never over the shipped checkpoint. The shipped checkpoint took two runs
(from scratch, then `--init-from`): services/depth/README.md gives both command lines.
"""

from __future__ import annotations

from pathlib import Path

import typer

from shared.checkpoints import default_train_dir


def train_depth_command(
    out: Path = typer.Option(None, help="checkpoint folder to write (default: a new out/train/depth-<timestamp>/; "
                                        "give --out checkpoints/depth on purpose to replace the shipped one)"),
    minutes: float = typer.Option(None, help="optimisation time budget (default: TrainConfig.minutes = 10)"),
    steps: int = typer.Option(None, help="optional step cap"),
    scenes: int = typer.Option(None, help="training scenes (random layouts and random novel objects)"),
    poses: int = typer.Option(None, help="robot poses rendered per scene"),
    batch_size: int = typer.Option(None, help="renders per optimisation step (default: 16)"),
    lr: float = typer.Option(None, help="peak AdamW learning rate (warm-up, then cosine) (default: 2e-3)"),
    threads: int = typer.Option(None, help="torch threads (the cores are shared)"),
    seed: int = typer.Option(None, help="seed of the scenes, poses and initialisation (default: 0)"),
    robot_weight: float = typer.Option(None, help="loss weight of robot pixels (default: same as other objects, 4)"),
    near_fraction: float = typer.Option(None, help="share of gripper poses next to a distractor (default: 0.6)"),
    init_from: Path = typer.Option(None, help="continue from this checkpoint folder (a fine-tune on new renders)"),
    progress: bool = typer.Option(True, help="show progress bars"),
) -> None:
    """Train the embedded depth U-Net on simulator renders and write a safetensors checkpoint."""
    from shared.logs import configure_logging

    from services.depth.train import TrainConfig, train_depth

    configure_logging("depth-train")
    given = {"minutes": minutes, "steps": steps, "n_scenes": scenes, "poses_per_scene": poses,
             "batch_size": batch_size, "lr": lr, "threads": threads, "seed": seed,
             "robot_weight": robot_weight, "near_fraction": near_fraction, "init_from": init_from}
    cfg = TrainConfig(**{k: v for k, v in given.items() if v is not None})
    out = out if out is not None else default_train_dir("depth")
    meta = train_depth(out, cfg, progress=progress)
    typer.echo(f"wrote {out}: {meta['steps']} steps in {meta['train_s']:.0f}s, val MAE {meta['val']['mae_m']:.4f} m, "
               f"AbsRel {meta['val']['absrel']:.4f}")
