"""The embedded backend: our own U-Net trained on simulator renders (`reoi train depth`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.depth.backends.base import DepthBackend


class EmbeddedDepth(DepthBackend):
    name = "embedded"

    def __init__(self, checkpoint: Path, threads: int = 1):
        import torch

        from services.depth.model.checkpoint import load_checkpoint

        torch.set_num_threads(threads)
        self._torch = torch
        self._checkpoint = Path(checkpoint)
        # channels_last: oneDNN's faster convolution layout on CPU (same numbers; 64 frames 198 -> 143 ms, 1 thread)
        self.net = load_checkpoint(self._checkpoint).to(memory_format=torch.channels_last)
        self.image_size = self.net.cfg.image_size

    @classmethod
    def from_settings(cls, settings) -> "EmbeddedDepth":
        return cls(settings.depth_checkpoint, threads=settings.torch_threads)

    @property
    def model(self) -> str | None:
        return self._checkpoint.name

    def spec_mismatches(self, spec) -> list[str]:
        """Where `spec` does not fit the checkpoint (image size, depth range)."""
        from services.depth.fit import checkpoint_mismatches

        return checkpoint_mismatches(self._checkpoint, spec)

    def estimate(self, images: np.ndarray) -> np.ndarray:
        """images: N,H,W,3 uint8 (H = W = the network's image_size) -> depth: N,H,W float32."""
        if images.shape[1:3] != (self.image_size, self.image_size):
            raise ValueError(f"the embedded depth net takes {self.image_size}x{self.image_size} images")
        with self._torch.inference_mode():
            depth = self.net.predict(self._torch.from_numpy(np.require(images, requirements=["C", "W"])))
        return depth.numpy().astype(np.float32, copy=False)
