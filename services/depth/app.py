"""The depth service: `POST /v1/depth` (DepthRequest -> DepthResponse)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, FastAPI, Request

from shared.contracts import DepthRequest, DepthResponse
from shared.service import ERROR_RESPONSES, TensorRoute, create_service_app, get_backend, tensor_info
from shared.settings import Settings, get_settings

from services.depth.backends import load_backend
from services.depth.backends.base import DepthBackend
from services.depth.serving import DepthServing, depth_batcher

BackendDep = Annotated[DepthBackend, Depends(get_backend)]
router = APIRouter(prefix="/v1", tags=["depth"], route_class=TensorRoute)


@router.post(
    "/depth", response_model=DepthResponse,
    responses=ERROR_RESPONSES,
)
def estimate_depth(request: DepthRequest, backend: BackendDep, http: Request) -> DepthResponse:
    """Depth of N frames in one forward pass (shared with concurrent requests); with `id_maps`, each instance's
    median depth too."""
    return DepthServing(backend, http.app.state.spec, batcher=getattr(http.app.state, "batcher", None)).estimate(request)


def info_io(spec, backend=None):
    h, w = spec.image_shape
    return ([tensor_info("images", "uint8", [-1, h, w, 3], "N RGB frames")],
            [tensor_info("depth", "float32", [-1, h, w], "metres along the optical axis, larger is farther")])


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = create_service_app(
        "depth", settings, load_backend, router,
        description="Per-pixel depth (larger is farther) and per-instance median depth.", io=info_io,
    )
    app.state.batcher = depth_batcher(settings)  # concurrent requests share forward passes (dynamic batching)
    return app
