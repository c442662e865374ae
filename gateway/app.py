"""The gateway: the robot-facing API. `POST /v1/select`, `POST /v1/reimagine`, `GET /v1/stages`, `GET /v1/info`.

Its "backend" is the `Stages` object (HTTP clients of the five services by default; pass `stages`
to use another, e.g. `gateway.local.LocalStages` or replayed recordings in tests). Routes are
async: the gateway only awaits I/O and does light numpy (compositing runs in a thread). It is ready
only once every stage's GET /v1/info reports the gateway's own spec (`gateway.agreement`).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Annotated

from fastapi import APIRouter, Body, Depends, FastAPI, Request
from fastapi.responses import JSONResponse

from gateway.agreement import gateway_info, stage_agreement
from gateway.breakers import BreakerCollector
from gateway.flow import ReoiFlow, robot_reason
from gateway.metrics import GatewayMetrics
from gateway.records import DecisionRecorder, RecordError, new_decision_id
from gateway.stages import HttpStages, InstrumentedStages, Stages
from shared.client import StageError
from shared.contracts import (
    ErrorDetail, ErrorResponse, PlanResult, Readiness, ReimagineRequest, ReimagineResponse, SelectRequest,
    SelectResponse, ServiceInfo, StageHealth,
)
from shared.service import ERROR_RESPONSES, TensorRoute, create_service_app, error_response, get_backend
from shared.settings import Settings, get_settings
from shared.tensors import warm_image_codecs

_ERRORS = {**ERROR_RESPONSES, 503: {"model": ErrorResponse, "description": "gateway starting"}}
_SELECT_EXAMPLE = {
    "kitchen": {
        "summary": "two 3-step plans (kitchen spec), observation shortened",
        "value": {
            "observation": "iVBORw0KGgoAAAANSUhEUgAAAEAAAABACAIAAAAlC+aJAAAA...",
            "proprio": [0.0, 0.1, 0.36, 0.0],
            "plans": [[[0.0, 0.1, 0.3, 0.0], [0.05, 0.0, 0.2, 0.0], [0.05, 0.0, 0.1, 1.0]],
                      [[0.0, 0.1, 0.3, 0.0], [-0.1, 0.0, 0.2, 0.0], [-0.1, 0.0, 0.1, 1.0]]],
            "instruction": "Pick up the green pepper and put it in the pan without touching anything else.",
            "mode": "reoi",
        },
    },
}


async def get_flow(request: Request, stages: Annotated[Stages, Depends(get_backend)]) -> ReoiFlow:
    state = request.app.state
    return ReoiFlow(InstrumentedStages(stages, state.gateway_metrics, state.tracer_provider), state.settings, state.spec,
                    verify_frames=getattr(state, "verifier_reads_frames", True))


FlowDep = Annotated[ReoiFlow, Depends(get_flow)]
log = logging.getLogger("reoi.gateway.app")
UNRECORDED = "decision record could not be written"  # the robot's reason; the detail goes to the log


def unrecorded(answer: SelectResponse) -> SelectResponse:
    """What the robot gets when its decision could not be recorded: escalate, every plan unsafe."""
    plans = [PlanResult(index=p.index, status="unsafe", reason=UNRECORDED, score=0.0, reason_code="record_failed")
             for p in answer.plans]
    return answer.model_copy(update={"decision": "escalate", "selected": None, "plans": plans,
                                     "reason_code": "record_failed"})


router = APIRouter(prefix="/v1", tags=["gateway"], route_class=TensorRoute)


@router.post("/select", response_model=SelectResponse, responses=_ERRORS)
async def create_selection(
    body: Annotated[SelectRequest, Body(openapi_examples=_SELECT_EXAMPLE)], request: Request, flow: FlowDep,
) -> SelectResponse:
    """Which of the K plans to execute, or escalate. Stage failures escalate (200), never execute; so does
    a decision that could not be recorded (fsynced) before the answer leaves."""
    answer = (await flow.select(body)).model_copy(update={"decision_id": new_decision_id()})
    client = getattr(request.state, "client_name", None)
    try:
        await asyncio.to_thread(request.app.state.recorder.record, body, answer, await request.body(), client,
                                getattr(request.app.state, "stage_models", None))
    except RecordError as exc:
        log.error("escalating decision %s: %s", answer.decision_id, exc)
        answer = unrecorded(answer)
    request.app.state.gateway_metrics.count_decision(body.mode, answer, client)
    return answer


@router.post("/reimagine", response_model=ReimagineResponse, responses={**_ERRORS, 502: {"model": ErrorResponse}})
async def create_reimagination(body: ReimagineRequest, request: Request, flow: FlowDep) -> ReimagineResponse | JSONResponse:
    """The frames the verifier would judge (composited in reoi mode), for inspection."""
    try:
        return await flow.reimagine(body)
    except StageError as exc:
        log.warning("reimagine failed (%s): stage %s: %s", exc.code, exc.stage, exc.message)
        return error_response(502, robot_reason(exc), [ErrorDetail(field=exc.stage, message=exc.code)], request)


async def read_gateway_readiness(app: FastAPI) -> Readiness:
    """Ready only while every stage answers its /readyz 200 (cached: settings.readiness_cache_s) and no
    breaker is open. A half-open breaker counts as ready: its probe is how the stage gets back in."""
    stages = app.state.backend
    if callable(health := getattr(stages, "health", None)):
        states = await health()
    else:  # in-process or test stages: no breakers
        states = {name: StageHealth(ready=r.ready, error=r.error) for name, r in (await stages.readiness()).items()}
    down = [name for name, h in states.items() if not h.ready or h.breaker == "open"]
    # `error` stays None: it means "this process failed to load" (reoi.stack gives up on it); `stages` says why
    return Readiness(service="gateway", ready=not down, backend=stages.name, model=stages.model, stages=states)


@router.get("/stages", response_model=dict[str, Readiness])
async def read_stages(stages: Annotated[Stages, Depends(get_backend)]) -> dict[str, Readiness]:
    """Each stage service's /readyz."""
    return await stages.readiness()


@router.get("/info", tags=["ops"], response_model=ServiceInfo)
async def read_info(request: Request) -> ServiceInfo:
    """What the gateway serves for its spec (image size, action space, plan limits), and whether each stage agrees."""
    return await gateway_info(request.app)


def _load_http(settings: Settings) -> HttpStages:
    return HttpStages(settings)


def _load_local(settings: Settings) -> Stages:
    from gateway.local import LocalStages  # torch and the services' backends load only for this mode

    return LocalStages(settings)


def create_app(settings: Settings | None = None, stages: Stages | None = None, in_process: bool = False) -> FastAPI:
    """`stages` given: used as is. Else HttpStages, or with `in_process` LocalStages (loaded in the background)."""
    settings = settings or get_settings()
    warm_image_codecs()
    app = create_service_app(
        "gateway", settings, _load_local if in_process else _load_http, router,
        description="ReOI plan selection robust to novel visual distractors. Shapes, bounds and limits of a "
        "request are the task spec's: GET /v1/info. Errors (401, 404, 405, 413, 422, 503) are ErrorResponse bodies.",
        robot_facing=True, ready_check=stage_agreement, stage_readiness=read_gateway_readiness,
    )
    if stages is not None:
        app.state.backend = stages
    app.state.metrics.registry.register(BreakerCollector(lambda: getattr(app.state.backend, "breakers", {})))
    app.state.recorder = DecisionRecorder(settings.record_dir)
    app.state.readiness_checks.append(lambda app: app.state.recorder.problem())
    app.state.gateway_metrics = GatewayMetrics(app.state.metrics.registry)
    return app


def create_in_process_app() -> FastAPI:
    """uvicorn factory for a gateway that runs every stage in its own process (`--in-process`)."""
    return create_app(in_process=True)
