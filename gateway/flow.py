"""ReoiFlow: the robot's two questions, answered by orchestrating the stages.

`select` (POST /v1/select): imagine every plan (`gateway.imagine`), ask the verifier to judge the
frames, answer the decision. It fails closed: any StageError (a stage unreachable, timing out,
answering non-2xx, garbage, or a well-formed answer that does not fit the request or the world), the
request's deadline passing, and any bug of the gateway's own becomes HTTP 200 `decision: "escalate"`,
`selected: null`, every plan unsafe -- never `execute`. The robot gets a stable `reason_code` and a short
reason ("stage depth failed", "stage verifier unavailable", ...); a stage's own error text goes only to
the log, under the request id. Bad robot input (an observation that is not a PNG/JPEG, or whose header
declares more than settings.max_image_pixels; plans that do not fit the spec's action space or limits)
raises TensorDecodeError / RequestValidationError before any stage is called: a 422 (gateway.validation).
The observation is decoded in a worker thread, never on the event loop. A frame of another size is fitted to
the spec's camera once (gateway.frames); the distractor boxes of the answer are in the robot's own camera
pixels (mapped back through the crop or letterbox).

`reimagine` (POST /v1/reimagine): the frames the verifier would judge, for inspection; a failed
stage raises StageError (the route answers 502).
"""

from __future__ import annotations

import asyncio
import logging
import time

import numpy as np

from gateway.imagine import Imaginer, Run
from gateway.pipeline import Imagination
from gateway import checks
from gateway.stages import Stages
from gateway.trust_region import apply_trust_region
from gateway.frames import FrameMap
from gateway.validation import check_request, read_camera_frame
from shared import deadlines
from shared.client import StageError
from shared.contracts import (
    PlanResult, ReimagineRequest, ReimagineResponse, SelectRequest, SelectResponse, StaticLayer, VerifyRequest,
)
from shared.logs import current_request_id, new_request_id
from shared.settings import Settings
from shared.spec import TaskSpec, spec_of
from shared.tensors import encode_array, encode_ids, encode_png

log = logging.getLogger("reoi.gateway.flow")
ALWAYS_NEEDED = ("world_model", "segmentation", "depth", "verifier")  # inpainting: only when a distractor is found


def robot_reason(exc: StageError) -> str:
    """The short, stable text the robot sees for a failed stage (never the stage's own message)."""
    return {
        "stage_unavailable": f"stage {exc.stage} unavailable",
        "deadline": f"deadline passed before stage {exc.stage} answered",
        "implausible": f"stage {exc.stage} answered implausibly",
    }.get(exc.code, f"stage {exc.stage} failed")


def escalation(plans: int, reason: str, code: str, run: Run, start: float, request_id: str) -> SelectResponse:
    run.timings_ms["total"] = round((time.perf_counter() - start) * 1e3, 3)
    return SelectResponse(
        decision="escalate", selected=None, reason_code=code,
        plans=[PlanResult(index=i, status="unsafe", reason=reason, reason_code=code, score=0.0) for i in range(plans)],
        distractors=run.distractors, timings_ms=run.timings_ms, request_id=request_id,
    )


def in_camera_pixels(run: Run, camera: FrameMap) -> None:
    """The run's distractor boxes, found in the fitted H x W frame, in the robot's camera pixels."""
    run.distractors = [d.model_copy(update={"bbox": camera.box_to_camera(d.bbox)}) for d in run.distractors]


def _png_frames(frames: np.ndarray) -> list[list[str]]:
    """frames: K,T,H,W,3 uint8 -> K lists of T base64 PNGs."""
    return [[encode_png(frame) for frame in plan] for plan in frames]


class ReoiFlow:
    def __init__(self, stages: Stages, settings: Settings, spec: TaskSpec | None = None, verify_frames: bool = True):
        self.stages = stages
        self.verify_frames = verify_frames  # False: the verifier judges layers alone (gateway.agreement.reads_frames)
        self.settings = settings
        self.spec = spec or spec_of(settings)
        self.imaginer = Imaginer(stages, settings, self.spec)

    async def select(self, request: SelectRequest) -> SelectResponse:
        start = time.perf_counter()
        request_id = current_request_id() or new_request_id()
        deadlines.tighten(request.deadline_ms)
        check_request(request, self.spec)
        observation, camera = await asyncio.to_thread(
            read_camera_frame, request.observation, self.spec, self.settings.max_image_pixels)
        plans = np.asarray(request.plans, dtype=np.float32)
        safety = None if request.safety_plan is None else np.asarray(request.safety_plan, dtype=np.float32)
        run = Run()
        try:
            if callable(check := getattr(self.stages, "check_available", None)):
                check(ALWAYS_NEEDED)  # an open breaker escalates before any stage is called
            imagined = await self.imaginer.imagine(observation, plans, request.proprio, safety, request.mode, run)
            verify = await asyncio.to_thread(
                self._verify_request, request.instruction or self.spec.instruction, imagined, self.verify_frames)
            answer = await run.timed("verify", self.stages.verify(verify))
            answer = checks.verdicts("verifier", answer, plans=plans.shape[0], steps=plans.shape[1])
            if imagined.trust is not None:  # the TrustRegion baseline: untrusted plans are rejected
                decision, selected, reason, verdicts = apply_trust_region(answer.verdicts, imagined.trust)
                answer = answer.model_copy(update={"decision": decision, "selected": selected, "reason": reason,
                                                   "verdicts": verdicts})
            frames = await asyncio.to_thread(_png_frames, imagined.frames) if request.return_frames else None
        except StageError as exc:
            log.warning("escalating (%s): stage %s: %s", exc.code, exc.stage, exc.message)
            in_camera_pixels(run, camera)
            return escalation(len(plans), robot_reason(exc), exc.code, run, start, request_id)
        except Exception:  # noqa: BLE001 - a gateway bug must not become an approval either
            log.exception("escalating (gateway_error): the gateway failed")
            in_camera_pixels(run, camera)
            return escalation(len(plans), "gateway error", "gateway_error", run, start, request_id)
        run.timings_ms["total"] = round((time.perf_counter() - start) * 1e3, 3)
        in_camera_pixels(run, camera)
        return SelectResponse(
            decision=answer.decision, selected=answer.selected,
            plans=[PlanResult(**v.model_dump(), frames=None if frames is None else frames[v.index]) for v in answer.verdicts],
            distractors=run.distractors, timings_ms=run.timings_ms, request_id=request_id,
        )

    async def reimagine(self, request: ReimagineRequest) -> ReimagineResponse:
        start = time.perf_counter()
        deadlines.tighten(request.deadline_ms)
        check_request(request, self.spec)
        observation, camera = await asyncio.to_thread(
            read_camera_frame, request.observation, self.spec, self.settings.max_image_pixels)
        plans = np.asarray(request.plans, dtype=np.float32)
        safety = None if request.safety_plan is None else np.asarray(request.safety_plan, dtype=np.float32)
        run = Run()
        imagined = await self.imaginer.imagine(observation, plans, request.proprio, safety, request.mode, run)
        run.timings_ms["total"] = round((time.perf_counter() - start) * 1e3, 3)
        in_camera_pixels(run, camera)
        return ReimagineResponse(
            mode=request.mode, frames=encode_array(imagined.frames),
            inpainted_observation=None if imagined.inpainted is None else encode_png(imagined.inpainted),
            distractors=run.distractors, timings_ms=run.timings_ms, request_id=current_request_id() or new_request_id(),
        )

    @staticmethod
    def _verify_request(instruction: str, imagined: Imagination, frames: bool = True) -> VerifyRequest:
        return VerifyRequest(
            instruction=instruction, frames=encode_array(imagined.frames) if frames else None,
            id_maps=encode_ids(imagined.id_maps),
            instances=imagined.instances, depth=encode_array(imagined.depth),
            static_layers=[
                StaticLayer(id=layer.id, label=layer.label, mask=encode_array(layer.mask.astype(np.uint8)),
                            depth=encode_array(layer.depth))
                for layer in imagined.layers + imagined.obstacles
            ],
        )
