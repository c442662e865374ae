"""The inpainting service: `POST /v1/inpaint` fills the masked pixels of N frames."""

from __future__ import annotations

from typing import Annotated, Callable

from fastapi import APIRouter, Depends, FastAPI, Request

from shared.contracts import InpaintRequest, InpaintResponse
from shared.service import ERROR_RESPONSES, TensorRoute, create_service_app, get_backend, tensor_info
from shared.settings import Settings, get_settings

from services.inpainting.backends import load_backend
from services.inpainting.backends.base import InpaintingBackend
from services.inpainting.serving import InpaintingServing


async def get_serving(request: Request, backend: Annotated[InpaintingBackend, Depends(get_backend)]) -> InpaintingServing:
    return InpaintingServing(backend, request.app.state.spec)


def info_io(spec, backend=None):
    h, w = spec.image_shape
    return ([tensor_info("images", "uint8", [-1, h, w, 3], "N RGB frames"),
             tensor_info("masks", "uint8", [-1, h, w], "nonzero pixels are filled in")],
            [tensor_info("images", "uint8", [-1, h, w, 3], "the filled frames")])


ServingDep = Annotated[InpaintingServing, Depends(get_serving)]
router = APIRouter(prefix="/v1", tags=["inpainting"], route_class=TensorRoute)


@router.post(
    "/inpaint", response_model=InpaintResponse,
    responses=ERROR_RESPONSES,
)
def inpaint_images(request: InpaintRequest, serving: ServingDep) -> InpaintResponse:
    """Fill the masked pixels of N frames."""
    return serving.inpaint(request)


def create_app(settings: Settings | None = None, loader: Callable[[Settings], object] = load_backend) -> FastAPI:
    return create_service_app(
        "inpainting", settings or get_settings(), loader, router,
        description="Fills masked pixels (removes distractors from an observation).", io=info_io,
    )
