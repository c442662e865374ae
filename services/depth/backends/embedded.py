"""The embedded backend: our own U-Net trained on simulator renders (`reoi train depth`), on settings.torch_device
(images go up through pinned memory, depth comes back in one sync). On the CPU a call's passes run side by side on
pass_threads threads (REOI_DEPTH_PASS_THREADS): the same passes, so the same numbers."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from services.depth.backends.base import DepthBackend
from shared.side_threads import submit


class EmbeddedDepth(DepthBackend):
    name = "embedded"

    def __init__(self, checkpoint: Path, threads: int = 1, device: str = "cpu", chunk: int = 0,
                 torch_dtype: str = "float32", pass_threads: int = 1):
        """chunk: forward passes of chunk..2*chunk-1 images inside one call (0: all at once). On the CPU
        cache-sized passes are faster (1024 frames: 13.0 s at once, 5.7 s in passes of 32) and, at 16 images or
        more a pass, give the same numbers as one pass (smaller passes differ in the last float bits).
        torch_dtype bfloat16: the passes run under autocast where the device computes it natively (depth still
        comes back float32). pass_threads: threads that run a call's passes side by side, each at `threads` intra-op
        threads (CPU only; a pass's images are the same as on one thread, and so is its depth)."""
        import torch

        from services.depth.model.checkpoint import load_checkpoint
        from services.torch_device import compute_dtype

        torch.set_num_threads(threads)
        self._torch = torch
        self._checkpoint = Path(checkpoint)
        self.device = torch.device(device)
        self.chunk = chunk
        self.dtype = compute_dtype(torch_dtype, self.device, "depth")
        # channels_last: oneDNN's faster convolution layout on CPU (same numbers; 64 frames 198 -> 143 ms, 1 thread)
        self.net = load_checkpoint(self._checkpoint, device=self.device).to(memory_format=torch.channels_last)
        self.image_size = self.net.cfg.image_size
        self.pass_threads = pass_threads if self.device.type == "cpu" else 1
        self._pool = ThreadPoolExecutor(pass_threads - 1, thread_name_prefix="depth-passes") if self.pass_threads > 1 else None

    @classmethod
    def from_settings(cls, settings) -> "EmbeddedDepth":
        return cls(settings.depth_checkpoint, threads=settings.torch_threads, device=settings.torch_device,
                   chunk=settings.depth_chunk_images, torch_dtype=settings.depth_torch_dtype or settings.torch_dtype,
                   pass_threads=settings.depth_pass_threads)

    @property
    def model(self) -> str | None:
        return self._checkpoint.name

    @property
    def precision(self) -> str:
        """What the network computes in (REOI_TORCH_DTYPE after the device check): float32 or bfloat16."""
        from services.torch_device import dtype_name

        return dtype_name(self.dtype)

    def spec_mismatches(self, spec) -> list[str]:
        """Where `spec` does not fit the checkpoint (image size, depth range)."""
        from services.depth.fit import checkpoint_mismatches

        return checkpoint_mismatches(self._checkpoint, spec)

    def estimate(self, images: np.ndarray) -> np.ndarray:
        """images: N,H,W,3 uint8 (H = W = the network's image_size) -> depth: N,H,W float32."""
        if images.shape[1:3] != (self.image_size, self.image_size):
            raise ValueError(f"the embedded depth net takes {self.image_size}x{self.image_size} images")
        from services.torch_device import to_host, upload

        passes = max(1, len(images) // self.chunk) if self.chunk else 1
        with self._torch.inference_mode():
            parts = upload(images, self.device).tensor_split(passes)
            threads = min(self.pass_threads, passes)  # 1 without a pool
            shares = [range(n, passes, threads) for n in range(threads)]  # pass i on thread i % threads
            later = [submit(self._pool, self._predict, parts, share) for share in shares[1:]]
            depth = self._predict(parts, shares[0])
            for future in later:
                depth.update(future.result())
            return to_host({"depth": self._torch.cat([depth[i] for i in range(passes)])})["depth"].astype(
                np.float32, copy=False)

    def _predict(self, parts, share: range) -> dict:
        """The passes `share` of `parts` (N,H,W,3 uint8 images on the device) -> {pass: N,H,W depth}, on the calling
        thread (inference mode and autocast hold per thread)."""
        from services.torch_device import autocast

        with self._torch.inference_mode(), autocast(self.device, self.dtype):
            return {i: self.net.predict(parts[i]) for i in share}
