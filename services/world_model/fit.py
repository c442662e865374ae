"""What a world-model checkpoint was trained for, read from its `config.json` (no torch), and whether a
TaskSpec fits it: image size, action dim and normalisation, proprio dim, frameskip and history.

Old checkpoints without a field get the WorldModelConfig default, the value they were trained with.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from services.world_model.model.config import WorldModelConfig
from shared.backends import checkpoint_mismatches as shared_checkpoint_mismatches, image_mismatch

CONFIG_FILE = "config.json"
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(WorldModelConfig) if f.default is not dataclasses.MISSING}


def trained_for(folder: Path) -> dict:
    """-> {image: (H, W), action_dim, proprio_dim, frameskip, num_hist, action_mean, action_std}."""
    cfg = {**_DEFAULTS, **json.loads((Path(folder) / CONFIG_FILE).read_text())}
    norm = cfg.get("norm") or {}
    dim = int(cfg["action_dim"])
    return {
        "image": (int(cfg["image_size"]), int(cfg["image_size"])), "action_dim": dim,
        "proprio_dim": int(cfg["proprio_dim"]), "frameskip": int(cfg["frameskip"]), "num_hist": int(cfg["num_hist"]),
        "action_mean": list(norm.get("action_mean", [0.0] * dim)), "action_std": list(norm.get("action_std", [1.0] * dim)),
    }


def mismatches(trained: dict, spec) -> list[str]:
    """Where `spec` does not fit a checkpoint trained for `trained` ([] when it fits)."""
    out = image_mismatch(trained["image"], spec, "predicts")
    if trained["action_dim"] != spec.action.dim:
        out.append(f"action.dim: the checkpoint takes {trained['action_dim']}-d actions, the spec has {spec.action.dim}")
    if trained["proprio_dim"] != spec.proprio.dim:
        out.append(f"proprio: the checkpoint takes {trained['proprio_dim']} values, the spec has {spec.proprio.dim}")
    if len(trained["action_mean"]) != spec.action.dim or len(trained["action_std"]) != spec.action.dim:
        out.append(f"action normalisation has {len(trained['action_mean'])} entries for {spec.action.dim} axes")
    return out


def checkpoint_mismatches(folder: Path, spec) -> list[str]:
    """`mismatches` of the checkpoint in `folder`; a missing config is reported, not raised."""
    return shared_checkpoint_mismatches(folder, spec, trained_for, mismatches, CONFIG_FILE)
