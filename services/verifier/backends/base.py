"""The verifier backend interface: distractor identification and plan judgement on numpy arrays.

Shapes: frame0, frame_k: H,W,3 uint8; id_map: H,W int32; frames: K,T,H,W,3 uint8 (None where not `reads_frames`);
id_maps: K,T,H,W int32; depth: K,T,H,W float32 metres; statics: reinserted distractor layers.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from services.verifier.judge import Collider
from shared.contracts import Decision, DistractorScore, Instance, PlanVerdict


@dataclass(frozen=True)
class Judgement:
    """A backend's answer to a verify request: the verdict per plan and the decision over them."""

    decision: Decision
    selected: int | None
    reason: str
    verdicts: list[PlanVerdict]


class VerifierBackend(ABC):
    name: str

    @property
    def reads_frames(self) -> bool:
        """Whether `verify` looks at the frames' pixels (a VLM, a colour rule) or only at the layers (id maps, depth,
        instances, statics). GET /v1/info lists `frames` among the inputs only when it does, and the gateway then
        leaves them out of its verify requests: 3/8 of the K=8 request's bytes. Default: it does."""
        return True

    @property
    def model(self) -> str | None:
        return None

    @abstractmethod
    def identify_distractors(
        self, frame0: np.ndarray, frame_k: np.ndarray, id_map: np.ndarray, instances: list[Instance],
        overlay: str | None, k: int, novelty: np.ndarray | None = None,
    ) -> list[DistractorScore]:
        """One score per candidate instance; `flagged` ones are novel distractors. novelty: H_p,W_p float32, the world
        model's patch novelty of frame0 (> 1 novel) when it has a bank; backends may ignore it."""

    def propose_regions(self, frame0: np.ndarray, id_map: np.ndarray, instances: list[Instance],
                        novelty: np.ndarray) -> list[np.ndarray]:
        """Novel regions the segmentation gave no instance of their own (H,W bool masks, never over an `object`
        instance), from the patch novelty map (H_p,W_p); each becomes a flagged distractor. Default: none."""
        return []

    def group_distractors(self, id_map: np.ndarray, ids: list[int]) -> list[list[int]]:
        """Flagged ids of id_map (H,W int32, regions included) that are pieces of one object: groups of 2 or more,
        largest piece first. Default: none (every flagged id is a distractor of its own)."""
        return []

    @abstractmethod
    def verify(
        self, instruction: str, frames: np.ndarray, id_maps: np.ndarray, instances: list[list[list[Instance]]],
        depth: np.ndarray, statics: list[Collider],
    ) -> Judgement:
        """Judge K plans and decide: execute one or escalate."""
