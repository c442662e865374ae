"""The gateway: the robot-facing API. `POST /v1/select`, `POST /v1/reimagine`, `GET /v1/stages`, `GET /v1/info`.

Its "backend" is the `Stages` object (HTTP clients of the five services by default; pass `stages`
to use another, e.g. `gateway.local.LocalStages` or replayed recordings in tests). Routes are
async: the gateway only awaits I/O and does light numpy (compositing runs in a thread). It is ready
only once every stage's GET /v1/info reports the gateway's own spec (`gateway.agreement`).
"""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Body, Depends, FastAPI, Request
from fastapi.responses import JSONResponse

from gateway.agreement import gateway_info, stage_agreement
from gateway.flow import ReoiFlow
from gateway.records import DecisionRecorder
from gateway.stages import HttpStages, Stages
from shared.client import StageError
from shared.contracts import (
    ErrorDetail, ErrorResponse, Readiness, ReimagineRequest, ReimagineResponse, SelectRequest, SelectResponse,
    ServiceInfo,
)
from shared.service import ERROR_RESPONSES, create_service_app, error_response, get_backend
from shared.settings import Settings, get_settings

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


def get_flow(request: Request, stages: Annotated[Stages, Depends(get_backend)]) -> ReoiFlow:
    return ReoiFlow(stages, request.app.state.settings, request.app.state.spec)


FlowDep = Annotated[ReoiFlow, Depends(get_flow)]
router = APIRouter(prefix="/v1", tags=["gateway"])


@router.post("/select", response_model=SelectResponse, responses=_ERRORS)
async def create_selection(
    body: Annotated[SelectRequest, Body(openapi_examples=_SELECT_EXAMPLE)], request: Request, flow: FlowDep,
) -> SelectResponse:
    """Which of the K plans to execute, or escalate. Stage failures escalate (200), never execute."""
    answer = await flow.select(body)
    await asyncio.to_thread(request.app.state.recorder.record, body, answer, await request.body())
    return answer


@router.post("/reimagine", response_model=ReimagineResponse, responses={**_ERRORS, 502: {"model": ErrorResponse}})
async def create_reimagination(body: ReimagineRequest, request: Request, flow: FlowDep) -> ReimagineResponse | JSONResponse:
    """The frames the verifier would judge (composited in reoi mode), for inspection."""
    try:
        return await flow.reimagine(body)
    except StageError as exc:
        return error_response(502, f"stage {exc.stage} failed", [ErrorDetail(field=exc.stage, message=exc.message)], request)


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
    app = create_service_app(
        "gateway", settings, _load_local if in_process else _load_http, router,
        description="ReOI plan selection robust to novel visual distractors. Shapes, bounds and limits of a "
        "request are the task spec's: GET /v1/info. Errors (404, 405, 413, 422, 503) are ErrorResponse bodies.",
        ready_check=stage_agreement,
    )
    if stages is not None:
        app.state.backend = stages
    app.state.recorder = DecisionRecorder(settings.record_dir)
    return app


def create_in_process_app() -> FastAPI:
    """uvicorn factory for a gateway that runs every stage in its own process (`--in-process`)."""
    return create_app(in_process=True)
