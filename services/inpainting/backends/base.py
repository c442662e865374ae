"""The inpainting backend interface: fill masked pixels of a batch of frames."""

from __future__ import annotations

import abc

import numpy as np


class InpaintingBackend(abc.ABC):
    name: str = "base"

    @property
    def model(self) -> str | None:
        return None

    @abc.abstractmethod
    def inpaint(self, images: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """images: N,H,W,3 uint8, masks: N,H,W uint8 (nonzero = fill) -> N,H,W,3 uint8."""
