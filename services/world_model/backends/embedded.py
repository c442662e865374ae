"""The embedded world model (services/world_model/model) on torch, loaded from a checkpoint folder.

Wraps the model's own `WorldModelRuntime` on `device` (settings.torch_device: cpu, cuda, ...); torch is
imported only when this backend is built, with intra-op threads = settings.world_model_torch_threads.
All B plans go through the model in one batched rollout (the observation history is shared and
broadcast); moves longer than `substep_m` metres are predicted in sub-steps (model/substeps.py; 0 turns
that off). With torch_dtype bfloat16 (REOI_TORCH_DTYPE) the rollout runs under autocast where the device
computes bfloat16 natively (services/torch_device.py); `encode_patches` (novelty) stays float32. `rollout_batch` runs several requests (same history length and steps) in one rollout, each
with the sub-steps it would get alone; a request may be some rows of a larger one (its 4th entry: the
larger one's plans, which set the sub-steps), so a rollout split into chunks gives the frames of the whole.
With row_threads above 1 on the CPU, a batch's plans are rolled out in parts side by side, one thread each
(backends/row_split.py), once a check on load has found the parts' rows equal to the whole batch's.
"""

from __future__ import annotations

import contextlib
import json
import logging
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Iterator

import numpy as np

from services.world_model.backends.base import WorldModelBackend
from services.world_model.backends.row_split import part_requests, row_parts
from shared.side_threads import submit

log = logging.getLogger(__name__)


class EmbeddedWorldModel(WorldModelBackend):
    name = "embedded"

    def __init__(self, checkpoint: Path, torch_threads: int = 1, substep_m: float = 0.0, device: str = "cpu",
                 decode_chunk: int = 0, torch_dtype: str = "float32", row_threads: int = 1):
        """row_threads: threads that roll out parts of one batch's plans side by side (CPU only; 1: off)."""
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
        self.row_threads, self._pool = 1, None
        if row_threads > 1 and self.device.type == "cpu":
            self._pool = ThreadPoolExecutor(row_threads - 1, thread_name_prefix="rollout-rows")
            self.row_threads = row_threads
            if not self.row_split_ok():
                log.warning("world model: plans rolled out in parts do not equal the whole batch's on this CPU; "
                            "every batch runs on one thread (REOI_WORLD_MODEL_ROW_THREADS)")
                self.row_threads = 1

    @classmethod
    def from_settings(cls, settings) -> "EmbeddedWorldModel":
        return cls(settings.world_model_checkpoint, torch_threads=settings.world_model_torch_threads or
                   settings.torch_threads, substep_m=settings.world_model_substep_m, device=settings.torch_device,
                   decode_chunk=settings.world_model_decode_chunk,
                   torch_dtype=settings.world_model_torch_dtype or settings.torch_dtype,
                   row_threads=settings.world_model_row_threads)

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
        parts = [(0, sum(sizes))]
        if self.row_threads > 1 and requests[0][2] is not None:  # without proprio rows are not stable (batch_key)
            parts = row_parts(sizes, requests[0][1].shape[1], self.row_threads)
        if len(parts) == 1:
            out = self._roll_out_rows(requests, count_from)
        else:  # the first part on this thread, the others on the pool's, each at one intra-op thread
            later = [submit(self._pool, self._roll_out_rows, *part_requests(requests, count_from, lo, hi))
                     for lo, hi in parts[1:]]
            outs = [self._roll_out_rows(*part_requests(requests, count_from, *parts[0]))] + [f.result() for f in later]
            out = {key: np.concatenate([o[key] for o in outs]) for key in outs[0]}
        answers, lo = [], 0
        for n in sizes:
            answers.append({
                "frames": out["frames"][lo:lo + n],                                    # B,T,H,W,3 uint8
                "latents": out["latents"][lo:lo + n].astype(np.float32, copy=False),   # B,T,P,D
                "obs_latent": out["obs_latent"][lo].astype(np.float32),                # P,D (shared history: same for all b)
            })
            lo += n
        return answers

    def _roll_out_rows(self, requests: list[tuple], count_from: list) -> dict[str, np.ndarray]:
        """One rollout of the requests' plans, concatenated in order (each its own segment) -> rollout_numpy's dict."""
        sizes = [len(plans) for _, plans, _ in requests]
        if len(requests) == 1:
            observations, plans, proprio = requests[0]
        else:  # every plan gets its own request's history and proprio
            observations = np.concatenate([np.broadcast_to(o[None], (len(p), *o.shape)) for o, p, _ in requests])
            plans = np.concatenate([p for _, p, _ in requests])
            proprio = None if requests[0][2] is None else np.concatenate(
                [np.broadcast_to(np.asarray(q, np.float32), (len(p), np.asarray(q).shape[-1])) for _, p, q in requests])
        return self.runtime.rollout_numpy(observations, plans, proprio, substep_m=self.substep_m, segments=sizes,
                                          count_from=None if all(c is None for c in count_from) else count_from)

    def row_split_ok(self, plans: int = 8, steps: int = 8) -> bool:
        """Whether this CPU's kernels give a batch rolled out in parts (row_parts) the whole batch's frames and
        latents bit for bit: checked on load on a made-up request of `plans` x `steps` (random frame, moves long
        enough for sub-steps); the parts' shapes, not the numbers, decide the kernels."""
        cfg = self.runtime.cfg
        rng = np.random.default_rng(0)
        observations = rng.integers(0, 256, (1, cfg.image_size, cfg.image_size, 3), dtype=np.uint8)
        moves = rng.uniform(-0.15, 0.15, (plans, steps, cfg.action_dim)).astype(np.float32)
        request = (observations, np.cumsum(moves, 1), np.zeros(cfg.proprio_dim, np.float32))
        threads, self.row_threads = self.row_threads, 1
        try:
            whole = self.rollout_batch([request])[0]
        finally:
            self.row_threads = threads
        split = self.rollout_batch([request])[0]
        return all(np.array_equal(whole[key], split[key]) for key in ("frames", "latents", "obs_latent"))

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
