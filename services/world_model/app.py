"""The world-model service: `POST /v1/rollout` predicts the frames of B action plans in one batch."""

from __future__ import annotations

from typing import Annotated, Callable

from fastapi import APIRouter, Depends, FastAPI, Request

from shared.contracts import RolloutRequest, RolloutResponse
from shared.service import ERROR_RESPONSES, TensorRoute, create_service_app, get_backend, tensor_info
from shared.settings import Settings, get_settings

from services.world_model.backends import load_backend
from services.world_model.backends.base import WorldModelBackend
from services.world_model.serving import WorldModelServing, rollout_batcher


async def get_serving(request: Request, backend: Annotated[WorldModelBackend, Depends(get_backend)]) -> WorldModelServing:
    return WorldModelServing(backend, request.app.state.spec, batcher=getattr(request.app.state, "batcher", None))


def info_io(spec, backend=None):
    """GET /v1/info: the rollout's arrays for this spec."""
    (h, w), axes = spec.image_shape, ", ".join(f"{a.name} [{a.unit}]" for a in spec.action.axes)
    return ([tensor_info("observations", "uint8", [-1, h, w, 3], "observation history, oldest first"),
             tensor_info("plans", "float32", [-1, -1, spec.action.dim], f"B plans of T actions: {axes}")],
            [tensor_info("frames", "uint8", [-1, -1, h, w, 3], "frame t is the prediction after action t")])


ServingDep = Annotated[WorldModelServing, Depends(get_serving)]
router = APIRouter(prefix="/v1", tags=["world-model"], route_class=TensorRoute)


@router.post(
    "/rollout", response_model=RolloutResponse,
    responses=ERROR_RESPONSES,
)
def roll_out_plans(request: RolloutRequest, serving: ServingDep) -> RolloutResponse:
    """Predicted frames of B plans from one observation history, in one batched rollout."""
    return serving.rollout(request)


def create_app(settings: Settings | None = None, loader: Callable[[Settings], object] = load_backend) -> FastAPI:
    settings = settings or get_settings()
    app = create_service_app(
        "world_model", settings, loader, router,
        description="Action-conditioned video prediction: B plans from one observation history.", io=info_io,
    )
    app.state.batcher = rollout_batcher(settings)  # concurrent requests share rollouts (dynamic batching)
    return app
