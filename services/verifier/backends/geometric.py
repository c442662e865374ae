"""The embedded default backend: persistence statistics for distractors, layer geometry for plans.

Needs no model and no network. The RGB frames of a verify request are not read (they are what a
VLM backend would look at); the judgement uses only the layers, their depth and the static layers, by the
spec's task rule (`verifier.task_rule`): pick_and_place (judge.py) or push_to_zone (push_rule.py).
"""

from __future__ import annotations

import numpy as np

from services.verifier.backends.base import Judgement, VerifierBackend
from services.verifier.config import DistractorConfig, GeometryConfig
from services.verifier.grouping import group_flagged
from services.verifier.judge import Collider, decide, judge_plans
from services.verifier.push_rule import judge_push_plans
from services.verifier.persistence import identify_distractors, novelty_pixels, propose_regions, ssim_window
from shared.contracts import DistractorScore, Instance
from shared.service import BadInput


class GeometricBackend(VerifierBackend):
    name = "geometric"

    TASK_RULES = {"pick_and_place": judge_plans, "push_to_zone": judge_push_plans}

    def __init__(self, distractors: DistractorConfig | None = None, geometry: GeometryConfig | None = None,
                 task_rule: str = "pick_and_place"):
        if task_rule not in self.TASK_RULES:
            raise ValueError(f"unknown task rule {task_rule!r}; known: {', '.join(self.TASK_RULES)}")
        self.distractor_cfg = distractors or DistractorConfig()
        self.geometry_cfg = geometry or GeometryConfig()
        self.task_rule = task_rule

    @classmethod
    def from_settings(cls, settings) -> "GeometricBackend":
        """Thresholds from the spec (`spec.verifier`), pixel values scaled to its camera."""
        from services.verifier.config import configs_from_spec
        from shared.spec import spec_of

        spec = spec_of(settings)
        return cls(*configs_from_spec(spec), task_rule=spec.verifier.task_rule)

    @property
    def model(self) -> str | None:
        return "persistence+layers" if self.task_rule == "pick_and_place" else f"persistence+layers:{self.task_rule}"

    @property
    def reads_frames(self) -> bool:
        """pick_and_place judges the layers alone; push_to_zone may read the block's colour in the frames."""
        return self.task_rule == "push_to_zone"

    def identify_distractors(
        self, frame0: np.ndarray, frame_k: np.ndarray, id_map: np.ndarray, instances: list[Instance],
        overlay: str | None, k: int, novelty: np.ndarray | None = None,
    ) -> list[DistractorScore]:
        side = ssim_window(self.distractor_cfg)
        if min(frame0.shape[:2]) < side:
            raise BadInput("frame0", f"frames of {frame0.shape[1]}x{frame0.shape[0]} pixels are smaller than the "
                           f"{side}x{side} SSIM window the persistence test compares them with")
        return identify_distractors(frame0, frame_k, id_map, instances, self.distractor_cfg, k, novelty=novelty)

    def propose_regions(self, frame0: np.ndarray, id_map: np.ndarray, instances: list[Instance],
                        novelty: np.ndarray) -> list[np.ndarray]:
        return propose_regions(frame0, id_map, novelty_pixels(novelty, id_map.shape), self.distractor_cfg, instances)

    def group_distractors(self, id_map: np.ndarray, ids: list[int]) -> list[list[int]]:
        cfg = self.distractor_cfg
        return (group_flagged(id_map, ids, cfg.group_gap_px, cfg.group_solidity_drop, cfg.group_max_piece_px)
                if cfg.group_gap_px else [])

    def verify(
        self, instruction: str, frames: np.ndarray, id_maps: np.ndarray, instances: list[list[list[Instance]]],
        depth: np.ndarray, statics: list[Collider],
    ) -> Judgement:
        extra = {"frames": frames} if self.reads_frames else {}   # push_to_zone may read the block's colour
        verdicts = self.TASK_RULES[self.task_rule](id_maps, depth, instances, statics, self.geometry_cfg, **extra)
        decision, selected, reason = decide(verdicts)
        return Judgement(decision=decision, selected=selected, reason=reason, verdicts=verdicts)
