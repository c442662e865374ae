"""The depth backend interface: a batch of RGB frames in, per-pixel depth out."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class DepthBackend(ABC):
    """`estimate(images: N,H,W,3 uint8) -> depth: N,H,W float32`, larger is farther.

    The embedded backend returns metres along the camera's optical axis; a monocular relative-depth
    backend (e.g. Depth Anything) may return any scale, as long as larger means farther: callers
    only compare depths within one response.
    """

    name: str

    @property
    @abstractmethod
    def model(self) -> str | None:
        """What is loaded (checkpoint name or path), for /readyz."""

    @abstractmethod
    def estimate(self, images: np.ndarray) -> np.ndarray:
        """images: N,H,W,3 uint8 -> depth: N,H,W float32 (one forward pass for the batch)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (called at shutdown)."""
