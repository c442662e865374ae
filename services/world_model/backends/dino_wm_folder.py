"""A DINO-WM training output folder: its hydra.yaml, its checkpoints and the pickle trust gate.

Layout (what dino_wm's train.py writes into its hydra run dir):

    <folder>/hydra.yaml                     the resolved training config (OmegaConf.to_yaml(resolve=True))
    <folder>/checkpoints/model_<epoch>.pth  torch.save of a dict of whole pickled modules:
                                            predictor, decoder, action_encoder, proprio_encoder
                                            (+ encoder when it was trained, + optimizers, epoch)
    <folder>/checkpoints/model_latest.pth   the same as the last epoch's
    <folder>/norm_stats.json                ours, optional: the dataset's action/proprio mean and std

Whole-module pickles run code when loaded, so `load_pickled` - the only unsafe unpickling of
this project - refuses unless the setting TRUST_SETTING names this very folder. A decoder trained
apart (hydra.yaml env.decoder_path) is resolved against this folder, not dino_wm's source root as
dino_wm does: copy it into the folder, where the trust covers it.
DINO-WM computes the normalisation stats from its dataset at load time and does not store them;
`load_norm_stats` takes them from the settings' file, `<folder>/norm_stats.json` or hydra.yaml's
`norm_stats:` mapping (keys as in NormStats), or identity when the run had `normalize_action: false`
(DINO-WM then leaves both actions and proprio unnormalised).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from services.world_model.model.config import NormStats

TRUST_SETTING = "REOI_WORLD_MODEL_TRUST_PICKLE"
CONFIG_FILE = "hydra.yaml"
STATS_FILE = "norm_stats.json"
CHECKPOINT_DIR = "checkpoints"
REQUIRED_MODULES = ("predictor", "action_encoder", "proprio_encoder")
DEFAULT_MODEL_TARGET = "models.visual_world_model.VWorldModel"
DECODER_SCALE = 16  # DINO-WM: img_size // 16 patches per side (the VQ-VAE decoder upsamples 16x)


class UntrustedCheckpoint(PermissionError):
    """The folder's pickles were not trusted by the operator (see TRUST_SETTING)."""


@dataclass
class DinoWMConfig:
    """The hydra.yaml fields the backend uses (names as in dino_wm's conf/train.yaml)."""

    img_size: int = 224
    frameskip: int = 5
    num_hist: int = 3
    num_pred: int = 1
    concat_dim: int = 1
    action_emb_dim: int = 10
    proprio_emb_dim: int = 10
    num_action_repeat: int = 1
    num_proprio_repeat: int = 1
    has_decoder: bool = True
    normalize_action: bool = True
    encoder: dict[str, Any] = field(default_factory=lambda: {"name": "dinov2_vits14", "feature_key": "x_norm_patchtokens"})
    model: dict[str, Any] = field(default_factory=dict)
    env_name: str = "unknown"
    decoder_path: str | None = None  # env.decoder_path: a decoder trained apart, relative to the folder
    norm_stats: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.img_size % DECODER_SCALE:
            raise ValueError(f"hydra.yaml: img_size must be a multiple of {DECODER_SCALE}, got {self.img_size}")
        if self.frameskip < 1 or self.num_hist < 1:
            raise ValueError(f"hydra.yaml: need frameskip >= 1 and num_hist >= 1, got {self.frameskip}, {self.num_hist}")
        if self.num_pred != 1:
            raise ValueError(f"hydra.yaml: DINO-WM only supports num_pred=1, got {self.num_pred}")
        if self.concat_dim not in (0, 1):
            raise ValueError(f"hydra.yaml: concat_dim must be 0 or 1, got {self.concat_dim}")
        if not self.has_decoder:
            raise ValueError("hydra.yaml: has_decoder is false; the ReOI pipeline needs decoded frames")

    @property
    def encoder_image_size(self) -> int:
        """The side DINO-WM's VWorldModel resizes its input to before DINOv2 (224 -> 196 for 14 px patches)."""
        return self.img_size // DECODER_SCALE * int(self.encoder.get("patch_size", 14))

    @classmethod
    def from_yaml(cls, path: Path) -> "DinoWMConfig":
        raw = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(raw, dict):
            raise ValueError(f"{path}: not a mapping")
        keys = {f for f in cls.__dataclass_fields__ if f not in ("env_name", "decoder_path")}
        values = {k: raw[k] for k in keys if k in raw}
        env = raw.get("env") or {}
        values["env_name"] = str(env.get("name", "unknown"))
        values["decoder_path"] = env.get("decoder_path")
        return cls(**values)

    def model_kwargs(self) -> tuple[str, dict[str, Any]]:
        """(dotted class path, constructor kwargs other than the modules) of the world model, as
        dino_wm's plan.load_model builds it from hydra.yaml's `model:` section."""
        spec = {k: v for k, v in self.model.items() if k != "_target_"}
        kwargs = {"image_size": self.img_size, "num_hist": self.num_hist, "num_pred": self.num_pred, **spec}
        kwargs.update(proprio_dim=self.proprio_emb_dim, action_dim=self.action_emb_dim, concat_dim=self.concat_dim,
                      num_action_repeat=self.num_action_repeat, num_proprio_repeat=self.num_proprio_repeat)
        return str(self.model.get("_target_", DEFAULT_MODEL_TARGET)), kwargs


def find_checkpoint(folder: Path, epoch: int | None = None) -> Path:
    """The model file of `epoch`, else of the highest epoch, else model_latest.pth."""
    ckpt_dir = Path(folder) / CHECKPOINT_DIR
    if epoch is not None:
        path = ckpt_dir / f"model_{epoch}.pth"
        if not path.exists():
            raise FileNotFoundError(f"no checkpoint for epoch {epoch}: {path}")
        return path
    epochs = sorted((int(m.group(1)), p) for p in ckpt_dir.glob("model_*.pth") if (m := re.fullmatch(r"model_(\d+)\.pth", p.name)))
    if epochs:
        return epochs[-1][1]
    latest = ckpt_dir / "model_latest.pth"
    if latest.exists():
        return latest
    raise FileNotFoundError(f"no checkpoints/model_<epoch>.pth in {folder} (a DINO-WM training output folder)")


def check_trust(folder: Path, trusted: Path | str | None) -> Path:
    """-> the resolved folder, if `trusted` (the TRUST_SETTING value) names exactly it; else UntrustedCheckpoint."""
    root = Path(folder).resolve()
    if trusted is None or str(trusted) == "":
        raise UntrustedCheckpoint(
            f"{root} holds pickled modules, which run code when loaded; set {TRUST_SETTING}={root} "
            "to trust this folder (only for checkpoints you made or verified)")
    if Path(trusted).resolve() != root:
        raise UntrustedCheckpoint(f"{TRUST_SETTING}={trusted} names another folder than the checkpoint {root}; "
                                  f"set it to {root} to trust this one")
    return root


def load_pickled(path: Path, folder: Path, trusted: Path | str | None, device: str = "cpu") -> Any:
    """The one unsafe unpickling: `path` (inside `folder`) unpickled by torch (weights_only=False), only
    after check_trust(folder, trusted). map_location=device also moves DINO-WM's plain tensor
    attributes (its attention masks) that a later .to(device) would miss."""
    root = check_trust(folder, trusted)
    path = Path(path).resolve()
    if root not in path.parents:
        raise UntrustedCheckpoint(f"{path} is outside the trusted folder {root}")
    import torch

    return torch.load(path, map_location=device, weights_only=False)


def load_pickled_checkpoint(path: Path, folder: Path, trusted: Path | str | None, device: str = "cpu") -> dict:
    """A model_<epoch>.pth through load_pickled -> its dict of modules (REQUIRED_MODULES checked)."""
    payload = load_pickled(path, folder, trusted, device)
    if not isinstance(payload, dict):
        raise ValueError(f"{path}: expected a dict of modules, got {type(payload).__name__}")
    missing = [k for k in REQUIRED_MODULES if k not in payload]
    if missing:
        raise ValueError(f"{path}: missing {', '.join(missing)} (keys: {', '.join(sorted(payload))})")
    return payload


def load_norm_stats(folder: Path, cfg: DinoWMConfig, stats_file: Path | None = None, action_dim: int = 4,
                    proprio_dim: int = 4) -> NormStats:
    """Action/proprio normalisation stats (NormStats keys), from the first of: `stats_file`,
    <folder>/norm_stats.json, hydra.yaml's norm_stats; identity (of the given dims) if the run did not normalise."""
    for path in (stats_file, Path(folder) / STATS_FILE):
        if path is not None and Path(path).exists():
            return NormStats(**json.loads(Path(path).read_text()))
    if cfg.norm_stats:
        return NormStats(**cfg.norm_stats)
    if not cfg.normalize_action:
        return NormStats.identity(action_dim, proprio_dim)
    raise FileNotFoundError(
        f"{folder}: the run normalised actions and proprio (normalize_action: true) but no stats were found; "
        f"write its dataset's action_mean/action_std/proprio_mean/proprio_std to {Path(folder) / STATS_FILE}")
