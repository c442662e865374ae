"""The verifier service: `POST /v1/distractors` (which objects are novel distractors) and
`POST /v1/verify` (judge K reimagined plans, select one or escalate)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, FastAPI

from services.verifier.backends import VerifierBackend, load_backend
from services.verifier.serving import VerifierServing
from shared.contracts import DistractorRequest, DistractorResponse, VerifyRequest, VerifyResponse
from shared.service import ERROR_RESPONSES, TensorRoute, create_service_app, get_backend, tensor_info
from shared.settings import Settings, get_settings
from shared.tensors import ID_WIRE_DTYPES

BackendDep = Annotated[VerifierBackend, Depends(get_backend)]
router = APIRouter(prefix="/v1", tags=["verifier"], route_class=TensorRoute)


@router.post("/distractors", response_model=DistractorResponse, responses=ERROR_RESPONSES)
def identify_distractors(request: DistractorRequest, backend: BackendDep) -> DistractorResponse:
    return VerifierServing(backend).identify_distractors(request)


@router.post("/verify", response_model=VerifyResponse, responses=ERROR_RESPONSES)
def verify_plans(request: VerifyRequest, backend: BackendDep) -> VerifyResponse:
    return VerifierServing(backend).verify(request)


def info_io(spec, backend=None):
    """The verify request's arrays; `frames` only when the backend reads them (unknown while it loads: listed)."""
    h, w = spec.image_shape
    frames = [] if not getattr(backend, "reads_frames", True) else [
        tensor_info("frames", "uint8", [-1, -1, h, w, 3], "K plans x T frames to judge")]
    layers = [tensor_info("id_maps", ID_WIRE_DTYPES, [-1, -1, h, w], "layers of each predicted frame"),
              tensor_info("depth", "float32", [-1, -1, h, w], "depth of each predicted frame, metres")]
    return frames + layers, []


def create_app(settings: Settings | None = None) -> FastAPI:
    return create_service_app(
        "verifier", settings or get_settings(), load_backend, router,
        description="Novel-distractor identification by persistence and geometric plan verification.", io=info_io,
    )
