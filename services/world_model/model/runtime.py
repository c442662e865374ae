"""`WorldModelRuntime`: the numpy-in, numpy-out wrapper the world-model service uses.

    rt = WorldModelRuntime.from_checkpoint("checkpoints/world_model", threads=2)
    out = rt.rollout_numpy(observations, plans)   # observations: N_h,H,W,3 or B,N_h,H,W,3 uint8; plans: B,T,4
    out["frames"]  # B,T,H,W,3 uint8 (frame t+1 after action t)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from services.torch_device import autocast, to_host, upload
from services.world_model.model.checkpoint import load_checkpoint
from services.world_model.model.world_model import WorldModel


class WorldModelRuntime:
    def __init__(self, model: WorldModel, threads: int | None = None, device: str = "cpu", decode_chunk: int = 0,
                 dtype: torch.dtype | None = None):
        if threads is not None:
            if threads < 1:
                raise ValueError("threads must be >= 1")
            torch.set_num_threads(threads)
        self.model = model.to(device).eval()
        self.device = torch.device(device)
        self.cfg = model.cfg
        self.decode_chunk = decode_chunk  # frames decoded at a time (WorldModel.decode_in_chunks; 0: all at once)
        self.dtype = dtype  # the rollout's autocast dtype (torch_device.compute_dtype; None: float32)

    @classmethod
    def from_checkpoint(cls, folder: str | Path, threads: int | None = None, device: str = "cpu",
                        decode_chunk: int = 0, dtype: torch.dtype | None = None) -> "WorldModelRuntime":
        return cls(load_checkpoint(Path(folder), device=device), threads=threads, device=device, decode_chunk=decode_chunk,
                   dtype=dtype)

    @property
    def image_size(self) -> int:
        return self.cfg.image_size

    def rollout_numpy(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None = None,
                      history_actions: np.ndarray | None = None, substep_m: float | None = None,
                      segments: list[int] | None = None,
                      count_from: list[np.ndarray | None] | None = None) -> dict[str, np.ndarray]:
        """observations: N_h,H,W,3 uint8 (shared by all plans) or B,N_h,H,W,3 (N_h in 1..num_hist, oldest first);
        plans: B,T,4 float32 raw actions; proprio: 4 or B,4 of the latest frame, or None (estimated);
        history_actions: N_h-1,4 or B,N_h-1,4, or None; substep_m: longest move predicted in one pass
        (model/substeps.py), None or 0: one pass per action; segments: sizes of independent requests batched
        together (WorldModel.rollout); count_from: per segment, None or the whole request's plans K,T,4 whose
        rows the segment is (WorldModel.rollout). The inputs go to the device once and the outputs come back in one sync;
        with `dtype` (bfloat16) the model runs under autocast and the outputs still come back float32 / uint8.
        -> dict(frames: B,T,H,W,3 uint8, latents: B,T,P,D float32, proprio: B,T,4 float32, obs_latent: B,P,D float32).
        """
        obs = np.asarray(observations)
        plans = np.asarray(plans, dtype=np.float32)
        if plans.ndim != 3 or plans.shape[-1] != self.cfg.action_dim:
            raise ValueError(f"plans must be B,T,{self.cfg.action_dim}, got {plans.shape}")
        b = plans.shape[0]
        if obs.ndim == 4:
            obs = np.broadcast_to(obs[None], (b, *obs.shape))
        s = self.cfg.image_size
        if obs.ndim != 5 or obs.shape[0] != b or obs.shape[2:] != (s, s, 3) or obs.dtype != np.uint8:
            raise ValueError(f"observations must be N_h,{s},{s},3 or {b},N_h,{s},{s},3 uint8, got {obs.shape} {obs.dtype}")
        with torch.inference_mode():
            x = upload(obs, self.device).movedim(-1, -3).float() / 127.5 - 1
            p = self._per_plan(proprio, b, 1)
            h = self._per_plan(history_actions, b, 2)
            counts = None if count_from is None else [
                None if c is None else upload(np.asarray(c, np.float32), self.device) for c in count_from]
            with autocast(self.device, self.dtype):
                out = self.model.rollout(x, p, upload(plans, self.device), h, substep_m=substep_m, segments=segments,
                                         decode_chunk=self.decode_chunk, count_from=counts)
            return to_host(out)

    def _per_plan(self, arr: np.ndarray | None, b: int, ndim: int) -> torch.Tensor | None:
        if arr is None:
            return None
        arr = np.asarray(arr, dtype=np.float32)
        if arr.ndim == ndim:
            arr = np.broadcast_to(arr[None], (b, *arr.shape))
        return upload(arr, self.device)
