"""Checkpoint folders: `model.safetensors` (weights) + `config.json` (WorldModelConfig). Never pickles.

A checkpoint folder may also hold a `meta.json` (training summary: steps, data, metrics); it is optional.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from shared.checkpoints import loading

from services.world_model.model.config import WorldModelConfig
from services.world_model.model.world_model import WorldModel

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
META_FILE = "meta.json"


def save_checkpoint(model: WorldModel, folder: Path, dtype: torch.dtype = torch.float16, meta: dict | None = None) -> Path:
    """Writes weights (floating tensors cast to `dtype`) and config into `folder`; returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = {
        k: (v.detach().to(dtype) if v.is_floating_point() else v.detach()).contiguous().clone()
        for k, v in model.state_dict().items()
    }
    save_file(state, str(folder / WEIGHTS_FILE), metadata={"format": "reoi-world-model", "dtype": str(dtype)})
    model.cfg.save(folder / CONFIG_FILE)
    if meta is not None:
        (folder / META_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    return folder


def load_checkpoint(folder: Path, device: str | torch.device = "cpu") -> WorldModel:
    """Builds a WorldModel from `folder`'s config and loads its weights as float32 (eval mode)."""
    folder = Path(folder)
    with loading(folder, "world model"):
        model = WorldModel(WorldModelConfig.load(folder / CONFIG_FILE))
        state = load_file(str(folder / WEIGHTS_FILE), device=str(device))
        state = {k: v.float() if v.is_floating_point() else v for k, v in state.items()}
        model.load_state_dict(state, strict=True)
    return model.to(device).eval()
