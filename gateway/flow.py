"""ReoiFlow: the robot's two questions, answered by orchestrating the stages.

`select` (POST /v1/select): imagine every plan (`gateway.imagine`), ask the verifier to judge the
frames, answer the decision. It fails closed: any StageError (a stage unreachable, timing out,
answering non-2xx, garbage, or a well-formed answer that does not fit the request) and any bug of
the gateway's own becomes HTTP 200 `decision: "escalate"`, `selected: null`, every plan unsafe with
the reason "stage X failed: ..." -- never `execute`. Bad robot input (an observation that is not
a PNG/JPEG of the spec's camera size, plans that do not fit the spec's action space or limits) raises
TensorDecodeError / RequestValidationError before any stage is called: a 422 (gateway.validation).

`reimagine` (POST /v1/reimagine): the frames the verifier would judge, for inspection; a failed
stage raises StageError (the route answers 502).
"""

from __future__ import annotations

import asyncio
import logging
import time

import numpy as np

from gateway.imagine import Imagination, Imaginer, Run
from gateway import checks
from gateway.stages import Stages
from gateway.trust_region import apply_trust_region
from gateway.validation import check_request, read_observation
from shared.client import StageError
from shared.contracts import (
    PlanResult, ReimagineRequest, ReimagineResponse, SelectRequest, SelectResponse, StaticLayer, VerifyRequest,
)
from shared.logs import current_request_id, new_request_id
from shared.settings import Settings
from shared.spec import TaskSpec, spec_of
from shared.tensors import encode_array, encode_png

log = logging.getLogger("reoi.gateway.flow")


def escalation(plans: int, reason: str, run: Run, start: float, request_id: str) -> SelectResponse:
    run.timings_ms["total"] = round((time.perf_counter() - start) * 1e3, 3)
    return SelectResponse(
        decision="escalate", selected=None,
        plans=[PlanResult(index=i, status="unsafe", reason=reason, score=0.0) for i in range(plans)],
        distractors=run.distractors, timings_ms=run.timings_ms, request_id=request_id,
    )


def _png_frames(frames: np.ndarray) -> list[list[str]]:
    """frames: K,T,H,W,3 uint8 -> K lists of T base64 PNGs."""
    return [[encode_png(frame) for frame in plan] for plan in frames]


class ReoiFlow:
    def __init__(self, stages: Stages, settings: Settings, spec: TaskSpec | None = None):
        self.stages = stages
        self.settings = settings
        self.spec = spec or spec_of(settings)
        self.imaginer = Imaginer(stages, settings, self.spec)

    async def select(self, request: SelectRequest) -> SelectResponse:
        start = time.perf_counter()
        request_id = current_request_id() or new_request_id()
        observation = read_observation(request.observation, self.spec, self.settings.max_image_pixels)
        check_request(request, self.spec)
        plans = np.asarray(request.plans, dtype=np.float32)
        safety = None if request.safety_plan is None else np.asarray(request.safety_plan, dtype=np.float32)
        run = Run()
        try:
            imagined = await self.imaginer.imagine(observation, plans, request.proprio, safety, request.mode, run)
            answer = await run.timed("verify", self.stages.verify(self._verify_request(request.instruction or self.spec.instruction, imagined)))
            answer = checks.verdicts("verifier", answer, plans=plans.shape[0], steps=plans.shape[1])
            if imagined.trust is not None:  # the TrustRegion baseline: untrusted plans are rejected
                decision, selected, reason, verdicts = apply_trust_region(answer.verdicts, imagined.trust)
                answer = answer.model_copy(update={"decision": decision, "selected": selected, "reason": reason,
                                                   "verdicts": verdicts})
            frames = await asyncio.to_thread(_png_frames, imagined.frames) if request.return_frames else None
        except StageError as exc:
            log.warning("escalating: stage %s failed: %s", exc.stage, exc.message)
            return escalation(len(plans), f"stage {exc.stage} failed: {exc.message}", run, start, request_id)
        except Exception as exc:  # noqa: BLE001 - a gateway bug must not become an approval either
            log.exception("escalating: the gateway failed")
            return escalation(len(plans), f"stage gateway failed: {type(exc).__name__}: {exc}", run, start, request_id)
        run.timings_ms["total"] = round((time.perf_counter() - start) * 1e3, 3)
        return SelectResponse(
            decision=answer.decision, selected=answer.selected,
            plans=[PlanResult(**v.model_dump(), frames=None if frames is None else frames[v.index]) for v in answer.verdicts],
            distractors=run.distractors, timings_ms=run.timings_ms, request_id=request_id,
        )

    async def reimagine(self, request: ReimagineRequest) -> ReimagineResponse:
        start = time.perf_counter()
        observation = read_observation(request.observation, self.spec, self.settings.max_image_pixels)
        check_request(request, self.spec)
        plans = np.asarray(request.plans, dtype=np.float32)
        safety = None if request.safety_plan is None else np.asarray(request.safety_plan, dtype=np.float32)
        run = Run()
        imagined = await self.imaginer.imagine(observation, plans, request.proprio, safety, request.mode, run)
        run.timings_ms["total"] = round((time.perf_counter() - start) * 1e3, 3)
        return ReimagineResponse(
            mode=request.mode, frames=encode_array(imagined.frames),
            inpainted_observation=None if imagined.inpainted is None else encode_png(imagined.inpainted),
            distractors=run.distractors, timings_ms=run.timings_ms, request_id=current_request_id() or new_request_id(),
        )

    @staticmethod
    def _verify_request(instruction: str, imagined: Imagination) -> VerifyRequest:
        return VerifyRequest(
            instruction=instruction, frames=encode_array(imagined.frames), id_maps=encode_array(imagined.id_maps),
            instances=imagined.instances, depth=encode_array(imagined.depth),
            static_layers=[
                StaticLayer(id=layer.id, label=layer.label, mask=encode_array(layer.mask.astype(np.uint8)),
                            depth=encode_array(layer.depth))
                for layer in imagined.layers + imagined.obstacles
            ],
        )
