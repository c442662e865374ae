"""The gateway: the robot-facing API. `POST /v1/select`, `POST /v1/reimagine`, `GET /v1/stages`.

Its "backend" is the `Stages` object (HTTP clients of the five services by default; pass `stages`
to use another, e.g. `reoi.inprocess.LocalStages` or replayed recordings in tests). Routes are
async: the gateway only awaits I/O and does light numpy (compositing runs in a thread).
"""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Depends, FastAPI, Request
from fastapi.responses import JSONResponse

from gateway.flow import ReoiFlow
from gateway.metrics import GatewayMetrics
from gateway.records import DecisionRecorder
from gateway.stages import HttpStages, InstrumentedStages, Stages
from shared.client import StageError
from shared.contracts import (
    ErrorDetail, ErrorResponse, Readiness, ReimagineRequest, ReimagineResponse, SelectRequest, SelectResponse,
)
from shared.service import create_service_app, error_response, get_backend
from shared.settings import Settings, get_settings

_ERRORS = {413: {"model": ErrorResponse}, 422: {"model": ErrorResponse}, 503: {"description": "gateway starting"}}


def get_flow(request: Request, stages: Annotated[Stages, Depends(get_backend)]) -> ReoiFlow:
    state = request.app.state
    return ReoiFlow(InstrumentedStages(stages, state.gateway_metrics, state.tracer_provider), state.settings)


FlowDep = Annotated[ReoiFlow, Depends(get_flow)]
router = APIRouter(prefix="/v1", tags=["gateway"])


@router.post("/select", response_model=SelectResponse, responses=_ERRORS)
async def create_selection(body: SelectRequest, request: Request, flow: FlowDep) -> SelectResponse:
    """Which of the K plans to execute, or escalate. Stage failures escalate (200), never execute."""
    answer = await flow.select(body)
    await asyncio.to_thread(request.app.state.recorder.record, body, answer, await request.body())
    request.app.state.gateway_metrics.count_decision(body.mode, answer, getattr(request.state, "client_name", "anonymous"))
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


def _load_http(settings: Settings) -> HttpStages:
    return HttpStages(settings)


def _load_local(settings: Settings) -> Stages:
    from reoi.inprocess import LocalStages  # torch and the services' backends load only for this mode

    return LocalStages(settings)


def create_app(settings: Settings | None = None, stages: Stages | None = None, in_process: bool = False) -> FastAPI:
    """`stages` given: used as is. Else HttpStages, or with `in_process` LocalStages (loaded in the background)."""
    settings = settings or get_settings()
    app = create_service_app(
        "gateway", settings, _load_local if in_process else _load_http, router,
        description="ReOI plan selection robust to novel visual distractors.",
    )
    if stages is not None:
        app.state.backend = stages
    app.state.recorder = DecisionRecorder(settings.record_dir)
    app.state.gateway_metrics = GatewayMetrics(app.state.metrics.registry)
    return app


def create_in_process_app() -> FastAPI:
    """uvicorn factory for a gateway that runs every stage in its own process (`--in-process`)."""
    return create_app(in_process=True)
