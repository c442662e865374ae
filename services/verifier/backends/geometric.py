"""The embedded default backend: persistence statistics for distractors, layer geometry for plans.

Needs no model and no network. The RGB frames of a verify request are not read (they are what a
VLM backend would look at); the judgement uses only the layers, their depth and the static layers.
"""

from __future__ import annotations

import numpy as np

from services.verifier.backends.base import Judgement, VerifierBackend
from services.verifier.config import DistractorConfig, GeometryConfig
from services.verifier.judge import Collider, decide, judge_plans
from services.verifier.persistence import identify_distractors, novelty_pixels, propose_regions
from shared.contracts import DistractorScore, Instance


class GeometricBackend(VerifierBackend):
    name = "geometric"

    def __init__(self, distractors: DistractorConfig | None = None, geometry: GeometryConfig | None = None):
        self.distractor_cfg = distractors or DistractorConfig()
        self.geometry_cfg = geometry or GeometryConfig()

    @property
    def model(self) -> str | None:
        return "persistence+layers"

    def identify_distractors(
        self, frame0: np.ndarray, frame_k: np.ndarray, id_map: np.ndarray, instances: list[Instance],
        overlay: str | None, k: int, novelty: np.ndarray | None = None,
    ) -> list[DistractorScore]:
        return identify_distractors(frame0, frame_k, id_map, instances, self.distractor_cfg, k, novelty=novelty)

    def propose_regions(self, frame0: np.ndarray, id_map: np.ndarray, instances: list[Instance],
                        novelty: np.ndarray) -> list[np.ndarray]:
        return propose_regions(frame0, id_map, novelty_pixels(novelty, id_map.shape), self.distractor_cfg, instances)

    def verify(
        self, instruction: str, frames: np.ndarray, id_maps: np.ndarray, instances: list[list[list[Instance]]],
        depth: np.ndarray, statics: list[Collider],
    ) -> Judgement:
        verdicts = judge_plans(id_maps, depth, instances, statics, self.geometry_cfg)
        decision, selected, reason = decide(verdicts)
        return Judgement(decision=decision, selected=selected, reason=reason, verdicts=verdicts)
