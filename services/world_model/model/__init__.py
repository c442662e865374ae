"""The embedded DINO-WM-style world model (torch). Importing this package does not import torch;
the names below load on first use: WorldModelConfig, WorldModel, WorldModelRuntime, ObservationEncoder,
load_checkpoint, save_checkpoint."""

from __future__ import annotations

_LAZY = {
    "WorldModelConfig": "services.world_model.model.config",
    "NormStats": "services.world_model.model.config",
    "WorldModel": "services.world_model.model.world_model",
    "ObservationEncoder": "services.world_model.model.encoders",
    "WorldModelRuntime": "services.world_model.model.runtime",
    "load_checkpoint": "services.world_model.model.checkpoint",
    "save_checkpoint": "services.world_model.model.checkpoint",
}

__all__ = list(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(name)
