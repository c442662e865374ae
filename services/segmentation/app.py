"""The segmentation service: `POST /v1/segment` gives instance masks (and numbered overlays) for N frames."""

from __future__ import annotations

from typing import Annotated, Callable

from fastapi import APIRouter, Depends, FastAPI, Request

from shared.contracts import SegmentRequest, SegmentResponse
from shared.service import ERROR_RESPONSES, TensorRoute, create_service_app, get_backend, tensor_info
from shared.settings import Settings, get_settings
from shared.tensors import ID_WIRE_DTYPES

from services.segmentation.backends import load_backend
from services.segmentation.backends.base import SegmentationBackend
from services.segmentation.serving import SegmentationServing


async def get_serving(request: Request, backend: Annotated[SegmentationBackend, Depends(get_backend)]) -> SegmentationServing:
    return SegmentationServing(backend, request.app.state.spec)


def info_io(spec, backend=None):
    h, w = spec.image_shape
    return ([tensor_info("images", "uint8", [-1, h, w, 3], "N RGB frames")],
            [tensor_info("id_maps", ID_WIRE_DTYPES, [-1, h, w], "instance id per pixel, 0 = background")])


ServingDep = Annotated[SegmentationServing, Depends(get_serving)]
router = APIRouter(prefix="/v1", tags=["segmentation"], route_class=TensorRoute)


@router.post(
    "/segment", response_model=SegmentResponse,
    responses=ERROR_RESPONSES,
)
def segment_images(request: SegmentRequest, serving: ServingDep) -> SegmentResponse:
    """Instance id maps of N frames (and, if asked, the numbered overlay per frame)."""
    return serving.segment(request)


def create_app(settings: Settings | None = None, loader: Callable[[Settings], object] = load_backend) -> FastAPI:
    return create_service_app(
        "segmentation", settings or get_settings(), loader, router,
        description="Instance segmentation of table-top frames: known classes plus novel `object`s.", io=info_io,
    )
