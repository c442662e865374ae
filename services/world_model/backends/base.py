"""The world-model backend interface: roll out B action plans from one observation history."""

from __future__ import annotations

import abc
from typing import Hashable

import numpy as np


class WorldModelBackend(abc.ABC):
    name: str = "base"
    max_history: int = 3          # observation frames the model conditions on (1..max_history accepted)

    @property
    def model(self) -> str | None:
        return None

    @abc.abstractmethod
    def rollout(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None) -> dict[str, np.ndarray]:
        """observations: N_h,H,W,3 uint8 (oldest first), plans: B,T,4 float32, proprio: (4,) float32 or None
        -> dict(frames: B,T,H,W,3 uint8 (frame t after action t), latents: B,T,P,D float32,
                obs_latent: P,D float32 latent of the last observation)."""

    def encode_patches(self, observations: np.ndarray) -> np.ndarray:
        """observations: N,H,W,3 uint8 -> N,Hp,Wp,D float32: the encoder's patch latents of each frame (what
        the novelty bank, services/world_model/novelty.py, is built from and scored against)."""
        raise NotImplementedError(f"the {self.name} world-model backend does not expose its encoder's patches")

    def batch_key(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None) -> Hashable:
        """Requests with equal keys may go to one `rollout_batch` call (shared.batching); default: any."""
        return None

    def rollout_batch(self, requests: list[tuple]) -> list[dict[str, np.ndarray]]:
        """[(observations, plans, proprio[, substeps_from]), ...] -> one `rollout` answer per request; default: one
        after another. substeps_from (None, or the whole request's plans when `plans` are some of its rows) matters
        only to a backend whose plans of one request share state (the embedded one's sub-steps); here rows are
        rolled out on their own."""
        return [self.rollout(*request[:3]) for request in requests]
