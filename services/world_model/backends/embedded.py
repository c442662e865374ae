"""The embedded world model (services/world_model/model) on torch, loaded from a checkpoint folder.

Wraps the model's own `WorldModelRuntime` on `device` (settings.torch_device: cpu, cuda, ...); torch is
imported only when this backend is built, with intra-op threads = settings.world_model_torch_threads.
All B plans go through the model in one batched rollout (the observation history is shared and
broadcast); moves longer than `substep_m` metres are predicted in sub-steps (model/substeps.py; 0 turns
that off). With torch_dtype bfloat16 (REOI_TORCH_DTYPE) the rollout runs under autocast where the device
computes bfloat16 natively (services/torch_device.py); `encode_patches` (novelty) stays float32. `rollout_batch` runs several requests (same history length and steps) in one rollout, each
with the sub-steps it would get alone; a request may be some rows of a larger one (its 4th entry: the
larger one's plans, which set the sub-steps), so a rollout split into chunks gives the frames of the whole.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Iterator

import numpy as np

from services.world_model.backends.base import WorldModelBackend


class EmbeddedWorldModel(WorldModelBackend):
    name = "embedded"

    def __init__(self, checkpoint: Path, torch_threads: int = 1, substep_m: float = 0.0, device: str = "cpu",
                 decode_chunk: int = 0, torch_dtype: str = "float32"):
        import torch

        from services.torch_device import compute_dtype
        from services.world_model.model.checkpoint import CONFIG_FILE, META_FILE
        from services.world_model.model.runtime import WorldModelRuntime

        self.checkpoint = checkpoint = Path(checkpoint)      # its folder also holds the trust region, if built
        if not (checkpoint / CONFIG_FILE).exists():
            raise FileNotFoundError(f"no world-model checkpoint in {checkpoint} (train one: `reoi train world-model`)")
        self.runtime = WorldModelRuntime.from_checkpoint(
            checkpoint, threads=torch_threads, device=device, decode_chunk=decode_chunk,
            dtype=compute_dtype(torch_dtype, torch.device(device), "world model"))
        self.device = self.runtime.device
        self.max_history = self.runtime.cfg.num_hist
        self.substep_m = substep_m
        meta_path = checkpoint / META_FILE
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        steps = meta.get("train", meta).get("step", meta.get("steps"))          # training steps, if recorded
        self._model = checkpoint.name + (f"@{steps}" if steps is not None else "")

    @classmethod
    def from_settings(cls, settings) -> "EmbeddedWorldModel":
        return cls(settings.world_model_checkpoint, torch_threads=settings.world_model_torch_threads or
                   settings.torch_threads, substep_m=settings.world_model_substep_m, device=settings.torch_device,
                   decode_chunk=settings.world_model_decode_chunk,
                   torch_dtype=settings.world_model_torch_dtype or settings.torch_dtype)

    @property
    def model(self) -> str:
        return self._model

    @property
    def precision(self) -> str:
        """What the rollout computes in (REOI_TORCH_DTYPE after the device check): float32 or bfloat16."""
        from services.torch_device import dtype_name

        return dtype_name(self.runtime.dtype)

    def spec_mismatches(self, spec) -> list[str]:
        """Where `spec` does not fit the checkpoint (image size, action and proprio dims, normalisation)."""
        from services.world_model.fit import checkpoint_mismatches

        return checkpoint_mismatches(self.checkpoint, spec)

    def rollout(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None) -> dict[str, np.ndarray]:
        return self.rollout_batch([(observations, plans, proprio)])[0]

    def batch_key(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None) -> tuple:
        """Requests with the same key can share one rollout: history length and steps, with proprio given. Without
        it the model estimates the start per row from the history, and those rows are not bit for bit the same
        across batch sizes (a few pixels differ): such a request shares its rollout with no other."""
        return (len(observations), plans.shape[1], None if proprio is not None else ("own", id(plans)))

    def rollout_batch(self, requests: list[tuple]) -> list[dict[str, np.ndarray]]:
        """[(observations, plans, proprio[, substeps_from]), ...]: substeps_from None or the K,T,4 plans of the
        whole request whose rows `plans` are (the sub-steps are counted over all of them)."""
        count_from = [r[3] if len(r) > 3 else None for r in requests]
        requests = [r[:3] for r in requests]
        if len({self.batch_key(*r) for r in requests}) != 1:
            raise ValueError("rollout_batch: requests differ in history length, steps or proprio (batch_key)")
        sizes = [len(plans) for _, plans, _ in requests]
        if len(requests) == 1:
            observations, plans, proprio = requests[0]
        else:  # every plan gets its own request's history and proprio
            observations = np.concatenate([np.broadcast_to(o[None], (len(p), *o.shape)) for o, p, _ in requests])
            plans = np.concatenate([p for _, p, _ in requests])
            proprio = None if requests[0][2] is None else np.concatenate(
                [np.broadcast_to(np.asarray(q, np.float32), (len(p), np.asarray(q).shape[-1])) for _, p, q in requests])
        out = self.runtime.rollout_numpy(observations, plans, proprio, substep_m=self.substep_m, segments=sizes,
                                         count_from=None if all(c is None for c in count_from) else count_from)
        answers, lo = [], 0
        for n in sizes:
            answers.append({
                "frames": out["frames"][lo:lo + n],                                    # B,T,H,W,3 uint8
                "latents": out["latents"][lo:lo + n].astype(np.float32, copy=False),   # B,T,P,D
                "obs_latent": out["obs_latent"][lo].astype(np.float32),                # P,D (shared history: same for all b)
            })
            lo += n
        return answers

    @contextlib.contextmanager
    def intra_op_threads(self, threads: int) -> Iterator[None]:
        """torch's intra-op threads for the calls inside, then back to what they were. torch.set_num_threads is
        process-wide: the batcher's one worker runs the rollouts, so only other torch work of this process
        (novelty, trust) that overlaps the window also gets these threads (the same numbers, more threads)."""
        import torch

        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            yield
        finally:
            torch.set_num_threads(before)

    def encode_patches(self, observations: np.ndarray) -> np.ndarray:
        import torch

        from services.torch_device import to_host, upload

        rt = self.runtime
        with torch.inference_mode():
            x = upload(np.asarray(observations, np.uint8), rt.device).movedim(-1, -3).float() / 127.5 - 1
            z = rt.model.encode(x[:, None])[:, 0]                         # N,P,D (WorldModel.encode: B,T,P,D)
            g = rt.cfg.grid
            return to_host({"z": z.reshape(len(observations), g, g, -1).float()})["z"]
