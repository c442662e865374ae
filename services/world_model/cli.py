"""`reoi train ...` commands (owned by the world-model service). torch is imported inside the commands."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

train_app = typer.Typer(no_args_is_help=True)

DEFAULT_CONFIG = Path(__file__).parent / "train_default.json"


@train_app.command("world-model")
def train_world_model(
    data: list[Path] = typer.Option([Path("data/train")], help="training dataset folder (shard_*.npz, see sim/README.md); "
                                    "repeat to train on several, concatenated"),
    out: Optional[Path] = typer.Option(None, help="run folder: state/, checkpoint/, samples/, log.jsonl (default: a new "
                                                  "out/train/world-model-<timestamp>/; --resume needs the run's --out)"),
    config: Optional[Path] = typer.Option(None, help="JSON/YAML with `model` and `train` sections "
                                                      "(default: the shipped services/world_model/train_default.json)"),
    val: Optional[Path] = typer.Option(Path("data/val"), help="held-out dataset for the per-epoch rollout SSIM (skipped if absent)"),
    minutes: Optional[float] = typer.Option(None, help="wall-time budget of training steps (overrides the config)"),
    epochs: Optional[int] = typer.Option(None, help="epoch budget (overrides the config; with --minutes, the first reached)"),
    resume: bool = typer.Option(False, "--resume", help="continue from the run folder's state/"),
    init_from: Optional[Path] = typer.Option(None, help="fine-tune: start from this checkpoint folder (its weights, model "
                                                        "config and normalisation; no autoencoder phase)"),
    seed: Optional[int] = typer.Option(None, help="random seed (overrides the config)"),
    threads: Optional[int] = typer.Option(None, help="torch intra-op threads (overrides the config)"),
    export: Optional[Path] = typer.Option(None, help="also write the final checkpoint here; give checkpoints/world_model "
                                                     "only on purpose: it replaces the shipped one"),
) -> None:
    """Train the embedded DINO-WM-style world model; the run folder's checkpoint/ is the result."""
    import shutil

    from services.world_model.train import CHECKPOINT_DIR, train
    from services.world_model.train_config import RunConfig
    from shared.checkpoints import default_train_dir

    if out is None:
        if resume:
            raise typer.BadParameter("--resume continues a run: give that run's folder with --out", param_hint="--out")
        out = default_train_dir("world-model")
    rc = RunConfig.load(config or DEFAULT_CONFIG)
    t = rc.train
    if minutes is not None or epochs is not None:
        t.minutes, t.epochs = minutes, epochs
    if seed is not None:
        t.seed = seed
    if threads is not None:
        t.threads = threads
    if init_from is not None:
        if not (init_from / "model.safetensors").is_file():
            raise typer.BadParameter(f"{init_from} is not a checkpoint folder (no model.safetensors)", param_hint="--init-from")
        t.init_from = str(init_from)
    t.__post_init__()
    record = train(data if len(data) > 1 else data[0], out, rc, resume=resume, val=val, log=typer.echo)
    if export is not None:
        export.mkdir(parents=True, exist_ok=True)
        for f in (out / CHECKPOINT_DIR).iterdir():
            shutil.copy2(f, export / f.name)
        typer.echo(f"exported checkpoint to {export}")
    typer.echo(f"done: {record}")


@train_app.command("novelty-bank")
def build_novelty_bank(
    out: Path = typer.Option(Path("out/train/novelty_bank"), help="folder for novelty_bank.safetensors + .json; the "
                             "shipped one is checkpoints/world_model (only written when --out names it)"),
    scenes: int = typer.Option(200, min=1, help="clean scenes whose patches form the bank"),
    seed: int = typer.Option(20000, help="first scene seed of the bank's scenes"),
    calib_scenes: int = typer.Option(60, min=1, help="other clean scenes that set the threshold"),
    calib_seed: int = typer.Option(21000, help="first scene seed of the threshold's scenes"),
    size: int = typer.Option(8000, min=1, help="coreset size (latents kept)"),
    quantile: float = typer.Option(0.95, help="threshold = this quantile of the highest patch distance per clean frame"),
) -> None:
    """Build the patch-novelty memory bank of the world model named by the settings (REOI_WORLD_MODEL_*)."""
    from services.world_model.backends import load_backend
    from services.world_model.novelty_build import BankConfig, build_bank
    from shared.settings import get_settings

    try:
        cfg = BankConfig(scenes=scenes, seed=seed, calib_scenes=calib_scenes, calib_seed=calib_seed, size=size,
                         quantile=quantile)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    bank = build_bank(load_backend(get_settings()), cfg, log=typer.echo)
    typer.echo(f"wrote {bank.save(out)} ({len(bank.bank)} x {bank.dim}, threshold {bank.threshold:.4f})")
