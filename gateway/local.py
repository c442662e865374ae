"""`LocalStages`: the five stages in this process, no HTTP (the gateway's `--in-process` mode).

It implements `gateway.stages.Stages` by calling each service's serving class (the same code the
service's route calls) in a worker thread, so the event loop stays free. Every exception a stage
raises -- a 422-style BadInput/TensorDecodeError or a backend bug -- becomes `StageError`, as over
HTTP. Backends load in the constructor (torch for world model and depth) and must fit the spec, as
a service process checks at start-up; services are imported here, lazily, so importing the gateway
never pulls them in. Comparing a request through
LocalStages with one through HttpStages measures what HTTP and JSON cost.
"""

from __future__ import annotations

import asyncio
import importlib
import logging
from typing import Any, Callable

from shared.client import StageError
from shared.contracts import (
    DepthRequest, DepthResponse, DistractorRequest, DistractorResponse, InpaintRequest, InpaintResponse,
    Readiness, RolloutRequest, RolloutResponse, SegmentRequest, SegmentResponse, ServiceInfo, VerifyRequest,
    VerifyResponse,
)
from shared.malloc import keep_large_blocks
from shared.native_threads import set_native_threads
from shared.service import service_info, spec_mismatches
from shared.settings import Settings
from shared.spec import TaskSpec, spec_of

log = logging.getLogger("reoi.gateway.local")

# service -> (serving module, serving class); each backend comes from services.<service>.backends.load_backend
SERVING = {
    "world_model": ("services.world_model.serving", "WorldModelServing"),
    "segmentation": ("services.segmentation.serving", "SegmentationServing"),
    "inpainting": ("services.inpainting.serving", "InpaintingServing"),
    "depth": ("services.depth.serving", "DepthServing"),
    "verifier": ("services.verifier.serving", "VerifierServing"),
}


def load_serving(service: str, settings: Settings, spec: TaskSpec | None = None) -> Any:
    """The serving object of `service` on its configured backend (loads the model); ValueError if the backend
    does not fit the spec."""
    spec = spec or spec_of(settings)
    module, cls = SERVING[service]
    backend = importlib.import_module(f"services.{service}.backends").load_backend(settings)
    mismatches = spec_mismatches(backend, spec)
    if mismatches:
        raise ValueError(f"{service} backend {backend.name} does not fit spec {spec.name!r}: {'; '.join(mismatches)}")
    return getattr(importlib.import_module(module), cls)(backend, spec)


def local_info(service: str, backend: Any, spec: TaskSpec) -> ServiceInfo:
    """The ServiceInfo of `service`'s app (services.<service>.app.info_io) for a backend loaded in this process."""
    return service_info(service, True, getattr(backend, "name", None), getattr(backend, "model", None),
                        getattr(backend, "precision", None), importlib.import_module(f"services.{service}.app").info_io,
                        spec, backend)


class LocalStages:
    name = "local"

    def __init__(self, settings: Settings, services: tuple[str, ...] = tuple(SERVING)):
        keep_large_blocks(settings.malloc_mmap_threshold_mb)  # as each service process does (shared.service)
        self.spec = spec_of(settings)
        self.servings = {service: load_serving(service, settings, self.spec) for service in services}
        set_native_threads(settings.native_threads)  # as each service process does (shared.service)

    @property
    def model(self) -> str | None:
        backend = getattr(self.servings.get("world_model"), "backend", None)
        return getattr(backend, "model", None)

    async def _call(self, service: str, method: str, request: Any) -> Any:
        try:
            serving = self.servings[service]
            operation: Callable[[Any], Any] = getattr(serving, method)
            return await asyncio.to_thread(operation, request)
        except Exception as exc:  # noqa: BLE001 - any failure of a stage is a StageError, as over HTTP
            raise StageError(service, f"{type(exc).__name__}: {exc}") from exc

    async def rollout(self, request: RolloutRequest) -> RolloutResponse:
        return await self._call("world_model", "rollout", request)

    async def segment(self, request: SegmentRequest) -> SegmentResponse:
        return await self._call("segmentation", "segment", request)

    async def inpaint(self, request: InpaintRequest) -> InpaintResponse:
        return await self._call("inpainting", "inpaint", request)

    async def depth(self, request: DepthRequest) -> DepthResponse:
        return await self._call("depth", "estimate", request)

    async def distractors(self, request: DistractorRequest) -> DistractorResponse:
        return await self._call("verifier", "identify_distractors", request)

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        return await self._call("verifier", "verify", request)

    async def readiness(self) -> dict[str, Readiness]:
        out = {}
        for service, serving in self.servings.items():
            backend = getattr(serving, "backend", None)
            out[service] = Readiness(service=service, ready=backend is not None, backend=getattr(backend, "name", None),
                                     model=getattr(backend, "model", None))
        return out

    async def stage_infos(self) -> dict[str, ServiceInfo | str]:
        """What each stage's GET /v1/info would say; every stage here runs with this process's spec."""
        return {service: local_info(service, serving.backend, self.spec) for service, serving in self.servings.items()}

    def close(self) -> None:
        for serving in self.servings.values():
            close = getattr(getattr(serving, "backend", None), "close", None)
            if callable(close):
                close()
