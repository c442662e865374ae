"""Steps 1-7 of a request: predict each plan's frames and the layers the verifier judges.

reoi:   roll out the safety-check plan | segment (with overlay) | depth of the observation
        -> verifier /v1/distractors on frame 0 and frame k
        -> none: as direct. Otherwise inpaint the (dilated) distractors, cut their layers from the
           original observation, roll out all K plans from the inpainted observation (one batch),
           segment | depth all K*T frames (one batch each), composite the layers back in; or, with
           settings.gateway_plan_chunk, the same in chunks of plans, pipelined (gateway.pipeline).
        Every other `object` of the observation (not flagged) also goes to the verifier as a static
        obstacle layer (settings.reoi_observed_obstacles): a distractor the detector missed fades in
        the predictions, but the robot must still not drive through it.
direct: roll out all K plans from the observation, segment | depth the frames, nothing composited.
trust_region: as direct, and the world model also checks each (observation, plan) against its
        trust region (the gateway then rejects untrusted plans: gateway.trust_region).

Shapes: observation H,W,3 uint8 (the spec's camera); plans K,T,A float32; frames K,T,H,W,3 uint8; id_maps K,T,H,W int32;
depth K,T,H,W float32. Every answer is checked against the request (`gateway.checks`).
"""

from __future__ import annotations

import contextvars
import time
from dataclasses import dataclass, field
from typing import Any, Awaitable

import numpy as np

from gateway import checks
from gateway.compositing import DistractorLayer
from gateway.layers import cut_layers, inpaint_mask
from gateway.pipeline import Imagination, gather_or_cancel, pipelined, plan_chunks
from gateway.safety import default_safety_plan
from gateway.stages import Stages
from shared.contracts import (
    DepthRequest, DistractorOut, DistractorRequest, InpaintRequest, RolloutRequest, SegmentRequest,
)
from shared.settings import Settings
from shared.spec import TaskSpec, spec_of
from shared.tensors import encode_array, encode_ids

OBSTACLE_LABEL = "object"   # observed instances of this label are static obstacles (shared.constants.LABELS)
# the timings key of the stage call being awaited (Run.timed); worker threads see it too (asyncio.to_thread copies
# the context), so an in-process bench can charge each call's CPU time to its stage (reoi.latency.CpuTimedStages)
STAGE = contextvars.ContextVar("reoi_stage", default=None)


@dataclass
class Run:
    """What one request has learned so far (kept when a later stage fails)."""

    timings_ms: dict[str, float] = field(default_factory=dict)
    distractors: list[DistractorOut] = field(default_factory=list)

    async def timed(self, key: str, awaitable: Awaitable[Any], add: bool = False) -> Any:
        """Await it, its wall ms under `key` (add: summed with the key's earlier calls, e.g. a pipeline's chunks)."""
        start, token = time.perf_counter(), STAGE.set(key)
        try:
            return await awaitable
        finally:
            STAGE.reset(token)
            elapsed = (time.perf_counter() - start) * 1e3 + (self.timings_ms.get(key, 0.0) if add else 0.0)
            self.timings_ms[key] = round(elapsed, 3)


class Imaginer:
    def __init__(self, stages: Stages, settings: Settings, spec: TaskSpec | None = None):
        self.stages = stages
        self.settings = settings
        self.spec = spec or spec_of(settings)

    async def imagine(
        self, observation: np.ndarray, plans: np.ndarray, proprio: list[float] | None,
        safety_plan: np.ndarray | None, mode: str, run: Run,
    ) -> Imagination:
        if mode in ("direct", "trust_region"):
            return await self.predict(observation, plans, proprio, run, trust=mode == "trust_region")
        if mode != "reoi":
            raise ValueError(f"unknown mode {mode!r}")
        if safety_plan is None:
            safety_plan = default_safety_plan(proprio, self.settings.distractor_frame_k, self.spec)
        obs = encode_array(observation[None])
        h, w = observation.shape[:2]
        rollout, segmented, depth = await gather_or_cancel(
            run.timed("rollout_safety", self.stages.rollout(
                RolloutRequest(observations=obs, proprio=proprio, plans=encode_array(safety_plan[None]),
                               return_novelty=self.settings.reoi_novelty))),
            run.timed("segment_obs", self.stages.segment(SegmentRequest(images=obs, return_overlay=True))),
            run.timed("depth_obs", self.stages.depth(DepthRequest(images=obs))),
        )
        steps = len(safety_plan)
        safety_frames = self._frames(
            checks.decode("world_model", rollout.frames, "frames", (1, steps, h, w, 3), "uint8"))[0]
        id_map = checks.decode_ids("segmentation", segmented.id_maps, "id_maps", (1, h, w))
        checks.instance_lists("segmentation", segmented.instances, 1, id_map)
        id_map, instances = id_map[0], segmented.instances[0]
        obs_depth = self._depth(checks.decode("depth", depth.depth, "depth", (1, h, w), "float32"))[0]

        novelty = None   # H_p,W_p float32, when the world model ships a novelty bank
        if self.settings.reoi_novelty and rollout.novelty is not None:
            novelty = encode_array(checks.decode("world_model", rollout.novelty, "novelty", (None, None), "float32"))

        k = min(self.settings.distractor_frame_k, steps)
        flagged = await run.timed("distractors", self.stages.distractors(DistractorRequest(
            frame0=encode_array(observation), frame_k=encode_array(safety_frames[k - 1]), id_map=encode_ids(id_map),
            instances=instances, overlay=(segmented.overlays or [None])[0], k=k, novelty=novelty,
        )))
        id_map, instances = checks.merge_regions("verifier", flagged, id_map, instances)   # novel regions, if any
        ids = checks.distractor_ids("verifier", flagged.distractor_ids, instances, flagged.scores)
        scores = {s.id: s.score for s in flagged.scores}
        by_id = {inst.id: inst for inst in instances}
        run.distractors = [   # one per object: pieces the verifier grouped are one distractor (issue 14)
            DistractorOut(mask_id=g[0], bbox=checks.union_box([by_id[i].bbox for i in g]),
                          score=max(scores.get(i, 1.0) for i in g), label=by_id[g[0]].label, parts=g if len(g) > 1 else [])
            for g in checks.distractor_groups("verifier", flagged.groups, ids)
        ]
        others = [i.id for i in instances if i.label == OBSTACLE_LABEL and i.id not in ids]
        obstacles = cut_layers(observation, id_map, obs_depth, instances, others) if self.settings.reoi_observed_obstacles else []
        if not ids:
            predicted = await self.predict(observation, plans, proprio, run)
            predicted.obstacles = obstacles
            return predicted

        mask = inpaint_mask(id_map, ids)
        filled = await run.timed("inpaint", self.stages.inpaint(
            InpaintRequest(images=obs, masks=encode_array(mask[None]))))
        inpainted = checks.decode("inpainting", filled.images, "images", (1, h, w, 3), "uint8")[0]
        layers = cut_layers(observation, id_map, obs_depth, instances, ids)
        predicted = await self.predict(inpainted, plans, proprio, run, layers=layers)
        predicted.layers, predicted.inpainted, predicted.obstacles = layers, inpainted, obstacles
        return predicted

    def _frames(self, frames: np.ndarray) -> np.ndarray:
        return checks.frame_statistics("world_model", frames, "frames", self.settings.min_frame_std)

    def _depth(self, depth: np.ndarray) -> np.ndarray:
        return checks.depth_range("depth", depth, self.settings.depth_min_m, self.settings.depth_max_m)

    async def predict(
        self, start: np.ndarray, plans: np.ndarray, proprio: list[float] | None, run: Run, trust: bool = False,
        layers: list[DistractorLayer] | None = None,
    ) -> Imagination:
        """Roll all K plans out from `start`, segment | depth the K*T frames, composite `layers` into them: in one
        batch each, or pipelined in chunks of settings.gateway_plan_chunk plans (gateway.pipeline; the same arrays)."""
        k, t = plans.shape[:2]
        # without the robot's proprio the world model estimates it per row, which is not bit-stable across batch sizes
        bounds = plan_chunks(k, t, self.settings.gateway_plan_chunk) if proprio is not None else [(0, k)]
        return await pipelined(self.stages, run, self.settings, start, plans, proprio, bounds, layers or [], trust)
