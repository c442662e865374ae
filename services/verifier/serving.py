"""`VerifierServing`: contracts in and out, numpy for the backend. Testable without HTTP; the
gateway's in-process mode calls it directly. Every shape or value problem is a 422 naming the field."""

from __future__ import annotations

import cv2
import numpy as np

from services.verifier.backends.base import VerifierBackend
from services.verifier.judge import Collider
from shared.contracts import (
    DistractorRequest, DistractorResponse, DistractorScore, Instance, VerifyRequest, VerifyResponse,
)
from shared.service import BadInput, check_batch
from shared.settings import get_settings
from shared.tensors import encode_array, encode_ids, expect_ids, expect_shape


def _finite(array: np.ndarray, field: str) -> np.ndarray:
    if not np.isfinite(array).all():
        raise BadInput(field, "contains NaN or infinite values")
    return array


class VerifierServing:
    def __init__(self, backend: VerifierBackend, spec=None, max_frames: int | None = None):
        self.backend = backend
        self.spec = spec  # frames of any size are judged; the spec's thresholds live in the backend
        self.max_frames = get_settings().max_rollout_frames if max_frames is None else max_frames

    def identify_distractors(self, request: DistractorRequest) -> DistractorResponse:
        """frame0, frame_k: H,W,3 uint8; id_map: H,W int32 (segmentation of frame0)."""
        frame0 = expect_shape(request.frame0.to_numpy("frame0"), "frame0", (None, None, 3), "uint8")
        h, w = frame0.shape[:2]
        frame_k = expect_shape(request.frame_k.to_numpy("frame_k"), "frame_k", (h, w, 3), "uint8")
        id_map = expect_ids(request.id_map.to_numpy("id_map"), "id_map", (h, w))
        ids = [i.id for i in request.instances]
        if len(set(ids)) != len(ids):
            raise BadInput("instances", f"instance ids must be unique, got {ids}")
        novelty = None
        if request.novelty is not None:
            novelty = _finite(expect_shape(request.novelty.to_numpy("novelty"), "novelty", (None, None), "float32"), "novelty")
            if min(novelty.shape) < 1 or novelty.shape[0] > h or novelty.shape[1] > w or (novelty < 0).any():
                raise BadInput("novelty", f"must be a non-negative H_p,W_p grid no larger than {h}x{w}, "
                                          f"got shape {tuple(novelty.shape)}")
        scores = self.backend.identify_distractors(frame0, frame_k, id_map, request.instances, request.overlay, request.k,
                                                   novelty=novelty)
        regions, added = None, []
        if novelty is not None:
            regions, added, extra = self._regions(frame0, id_map, request.instances, novelty,
                                                  max(ids + [int(id_map.max()), 0]))
            scores = scores + extra
        flagged = [s.id for s in scores if s.flagged]
        groups = self.backend.group_distractors(id_map if regions is None else np.where(regions > 0, regions, id_map),
                                                flagged)
        return DistractorResponse(
            distractor_ids=flagged, scores=scores, backend=self.backend.name,
            regions=None if regions is None else encode_ids(regions), region_instances=added, groups=groups,
        )

    def _regions(self, frame0: np.ndarray, id_map: np.ndarray, instances: list[Instance], novelty: np.ndarray,
                 last_id: int):
        """-> (H,W int32 map of the backend's proposed regions or None, their Instances, their flagged scores)."""
        objects = np.isin(id_map, [i.id for i in instances if i.label == "object"])
        masks = [m & ~objects for m in self.backend.propose_regions(frame0, id_map, instances, novelty)]
        masks = [m for m in masks if m.any()]
        if not masks:
            return None, [], []
        regions = np.zeros(id_map.shape, np.int32)
        added, scores = [], []
        grid = cv2.resize(novelty, (id_map.shape[1], id_map.shape[0]), interpolation=cv2.INTER_LINEAR)
        for n, mask in enumerate(masks, start=1):
            rid = last_id + n
            regions[mask & (regions == 0)] = rid
            ys, xs = np.nonzero(regions == rid)
            if xs.size == 0:
                continue
            nov = float(grid[ys, xs].max())
            added.append(Instance(id=rid, label="object", name="novel_region", score=min(1.0, nov / (1.0 + nov)),
                                  bbox=[int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1],
                                  area=int(xs.size)))
            scores.append(DistractorScore(id=rid, score=1.0, flagged=True, reason=(
                f"#{rid} (novel region, {xs.size} px): no instance of its own in the segmentation, but its patches "
                f"are {nov:.2f}x as far from the world model's clean scenes as clean patches go at most")))
        return regions, added, scores

    def verify(self, request: VerifyRequest) -> VerifyResponse:
        """frames: K,T,H,W,3 uint8 (or None for a backend that does not read them); id_maps: K,T,H,W ids;
        depth: K,T,H,W float32 metres; instances: K x T lists; static_layers: masks H,W uint8 and depths H,W float32."""
        frames = None
        if request.frames is not None:
            check_batch(request.frames, "frames", 2, self.max_frames, "frames (K x T)")
            frames = expect_shape(request.frames.to_numpy("frames"), "frames", (None, None, None, None, 3), "uint8")
        elif self.backend.reads_frames:
            raise BadInput("frames", f"the {self.backend.name} verifier judges the frames' pixels: send them")
        check_batch(request.id_maps, "id_maps", 2, self.max_frames, "frames (K x T)")
        shape = (None,) * 4 if frames is None else frames.shape[:4]
        id_maps = expect_ids(request.id_maps.to_numpy("id_maps"), "id_maps", shape)
        k, t, h, w = id_maps.shape
        if k < 1 or t < 1:
            field = "id_maps" if frames is None else "frames"
            raise BadInput(field, f"needs at least one plan and one step, got shape {tuple(id_maps.shape)}")
        depth = _finite(expect_shape(request.depth.to_numpy("depth"), "depth", (k, t, h, w), "float32"), "depth")
        if len(request.instances) != k or any(len(steps) != t for steps in request.instances):
            got = [len(steps) for steps in request.instances]
            raise BadInput("instances", f"expected {k} plans x {t} steps of instance lists, got steps per plan {got}")
        statics = []
        for n, layer in enumerate(request.static_layers):
            field = f"static_layers.{n}"
            mask = expect_shape(layer.mask.to_numpy(f"{field}.mask"), f"{field}.mask", (h, w), "uint8") > 0
            ldepth = expect_shape(layer.depth.to_numpy(f"{field}.depth"), f"{field}.depth", (h, w), "float32")
            _finite(ldepth[mask], f"{field}.depth")
            statics.append(Collider(id=layer.id, label=layer.label, mask=mask, depth=ldepth))
        result = self.backend.verify(request.instruction, frames, id_maps, request.instances, depth, statics)
        return VerifyResponse(
            decision=result.decision, selected=result.selected, reason=result.reason, verdicts=result.verdicts,
            backend=self.backend.name,
        )
