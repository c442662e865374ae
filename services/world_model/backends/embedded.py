"""The embedded world model (services/world_model/model) on CPU torch, loaded from a checkpoint folder.

torch is imported here only, when the backend is built; intra-op threads = settings.torch_threads.
All B plans go through the model in one batch: the observation history is shared, so it is encoded
once per request and broadcast.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from services.world_model.backends.base import WorldModelBackend


class EmbeddedWorldModel(WorldModelBackend):
    name = "embedded"

    def __init__(self, checkpoint: Path, torch_threads: int = 1):
        import torch

        from services.world_model.model.checkpoint import CONFIG_FILE, META_FILE, load_checkpoint

        checkpoint = Path(checkpoint)
        if not (checkpoint / CONFIG_FILE).exists():
            raise FileNotFoundError(f"no world-model checkpoint in {checkpoint} (train one: `reoi train world-model`)")
        torch.set_num_threads(torch_threads)
        self._torch = torch
        self.net = load_checkpoint(checkpoint, device="cpu")
        self.max_history = self.net.cfg.num_hist
        meta_path = checkpoint / META_FILE
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        steps = meta.get("steps", meta.get("step"))
        self._model = f"{checkpoint.name}" + (f"@{steps}" if steps is not None else "")

    @property
    def model(self) -> str:
        return self._model

    def rollout(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None) -> dict[str, np.ndarray]:
        torch = self._torch
        batch = len(plans)
        history = torch.from_numpy(np.ascontiguousarray(observations)).permute(0, 3, 1, 2).float() / 127.5 - 1.0
        history = history[None].expand(batch, -1, -1, -1, -1)                       # B,N_h,3,H,W in [-1,1]
        proprio0 = None if proprio is None else torch.from_numpy(np.asarray(proprio, np.float32))[None].expand(batch, -1)
        out = self.net.rollout(history, proprio0, torch.from_numpy(np.ascontiguousarray(plans, np.float32)))
        return {
            "frames": out["frames"].numpy(),
            "latents": out["latents"].float().numpy(),
            "obs_latent": out["obs_latent"][0].float().numpy(),
        }
