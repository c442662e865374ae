"""The embedded backend: our own U-Net trained on simulator renders (`reoi train depth`), on settings.torch_device
(images go up through pinned memory, depth comes back in one sync)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.depth.backends.base import DepthBackend


class EmbeddedDepth(DepthBackend):
    name = "embedded"

    def __init__(self, checkpoint: Path, threads: int = 1, device: str = "cpu"):
        import torch

        from services.depth.model.checkpoint import load_checkpoint

        torch.set_num_threads(threads)
        self._torch = torch
        self._checkpoint = Path(checkpoint)
        self.device = torch.device(device)
        # channels_last: oneDNN's faster convolution layout on CPU (same numbers; 64 frames 198 -> 143 ms, 1 thread)
        self.net = load_checkpoint(self._checkpoint, device=self.device).to(memory_format=torch.channels_last)
        self.image_size = self.net.cfg.image_size

    @property
    def model(self) -> str | None:
        return self._checkpoint.name

    def estimate(self, images: np.ndarray) -> np.ndarray:
        """images: N,H,W,3 uint8 (H = W = the network's image_size) -> depth: N,H,W float32."""
        if images.shape[1:3] != (self.image_size, self.image_size):
            raise ValueError(f"the embedded depth net takes {self.image_size}x{self.image_size} images")
        from services.torch_device import to_host, upload

        with self._torch.inference_mode():
            depth = self.net.predict(upload(images, self.device))
            return to_host({"depth": depth})["depth"].astype(np.float32, copy=False)
