"""The segmentation backend interface: instance id maps + instance descriptions for a batch."""

from __future__ import annotations

import abc

import numpy as np

from shared.contracts import Instance


class SegmentationBackend(abc.ABC):
    name: str = "base"

    @property
    def model(self) -> str | None:
        return None

    @abc.abstractmethod
    def segment(self, images: np.ndarray, prompts: list[str] | None = None) -> tuple[np.ndarray, list[list[Instance]]]:
        """images: N,H,W,3 uint8 -> id_maps: N,H,W int32 (0 = table/background, k = instances[n][k-1]),
        instances: N lists, ids 1..n_i in order. `prompts` are text prompts for backends with text
        grounding (e.g. Grounded-SAM); the colour-prototype backend ignores them."""
