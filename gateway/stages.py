"""The five stage services as the gateway sees them: one async method per stage operation.

`Stages` is the interface the ReOI flow is written against; every method raises
`shared.client.StageError` on any failure (unreachable, timeout, non-2xx, a body the contract
rejects). `HttpStages` calls the services over HTTP; `gateway.local.LocalStages` calls their
serving classes in this process (no HTTP). `stage_specs` is what each stage's GET /v1/info says its
spec is (the gateway is not ready while one disagrees with its own). Tests pass `transports` to replay recorded responses.
"""

from __future__ import annotations

import asyncio
from typing import Protocol

import httpx

from shared.client import ServiceClient
from shared.contracts import (
    DepthRequest, DepthResponse, DistractorRequest, DistractorResponse, InpaintRequest, InpaintResponse,
    Readiness, RolloutRequest, RolloutResponse, SegmentRequest, SegmentResponse, ServiceInfo, SpecInfo, VerifyRequest,
    VerifyResponse,
)
from shared.settings import Settings

STAGE_SERVICES = ("world_model", "segmentation", "inpainting", "depth", "verifier")


class Stages(Protocol):
    name: str  # "http" or "local": how the stages are reached

    @property
    def model(self) -> str | None: ...

    async def rollout(self, request: RolloutRequest) -> RolloutResponse: ...

    async def segment(self, request: SegmentRequest) -> SegmentResponse: ...

    async def inpaint(self, request: InpaintRequest) -> InpaintResponse: ...

    async def depth(self, request: DepthRequest) -> DepthResponse: ...

    async def distractors(self, request: DistractorRequest) -> DistractorResponse: ...

    async def verify(self, request: VerifyRequest) -> VerifyResponse: ...

    async def readiness(self) -> dict[str, Readiness]:
        """Each stage service's readiness (its /readyz), keyed by service name."""
        ...

    async def stage_specs(self) -> dict[str, SpecInfo | str]:
        """Each stage service's spec (from its GET /v1/info), or why it could not be read, keyed by service name."""
        ...


class HttpStages:
    """The stages over HTTP at settings.<service>_url, each call bounded by settings.stage_timeout_s."""

    name = "http"
    model = None

    def __init__(self, settings: Settings, transports: dict[str, httpx.AsyncBaseTransport] | None = None):
        transports = transports or {}
        unknown = set(transports) - set(STAGE_SERVICES)
        if unknown:
            raise ValueError(f"transports for unknown services {sorted(unknown)}; known: {', '.join(STAGE_SERVICES)}")
        self.clients = {
            service: ServiceClient(service, settings.url_of(service), settings.stage_timeout_s, transports.get(service))
            for service in STAGE_SERVICES
        }

    async def rollout(self, request: RolloutRequest) -> RolloutResponse:
        return await self.clients["world_model"].post("/v1/rollout", request, RolloutResponse)

    async def segment(self, request: SegmentRequest) -> SegmentResponse:
        return await self.clients["segmentation"].post("/v1/segment", request, SegmentResponse)

    async def inpaint(self, request: InpaintRequest) -> InpaintResponse:
        return await self.clients["inpainting"].post("/v1/inpaint", request, InpaintResponse)

    async def depth(self, request: DepthRequest) -> DepthResponse:
        return await self.clients["depth"].post("/v1/depth", request, DepthResponse)

    async def distractors(self, request: DistractorRequest) -> DistractorResponse:
        return await self.clients["verifier"].post("/v1/distractors", request, DistractorResponse)

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        return await self.clients["verifier"].post("/v1/verify", request, VerifyResponse)

    async def readiness(self) -> dict[str, Readiness]:
        async def one(service: str) -> Readiness:
            try:
                answer = await self.clients[service].get_json("/readyz")
                return Readiness.model_validate(answer["body"])
            except Exception as exc:  # noqa: BLE001 - unreachable or garbage: reported, not raised
                return Readiness(service=service, ready=False, error=f"{type(exc).__name__}: {exc}")

        answers = await asyncio.gather(*(one(s) for s in STAGE_SERVICES))
        return dict(zip(STAGE_SERVICES, answers))

    async def stage_specs(self) -> dict[str, SpecInfo | str]:
        async def one(service: str) -> SpecInfo | str:
            try:
                answer = await self.clients[service].get_json("/v1/info")
            except Exception as exc:  # noqa: BLE001 - unreachable: reported, not raised
                return f"GET /v1/info failed: {type(exc).__name__}: {exc}"
            if answer["status"] != 200:
                return f"GET /v1/info answered {answer['status']}"
            try:
                return ServiceInfo.model_validate(answer["body"]).spec
            except Exception as exc:  # noqa: BLE001 - a body that is not ServiceInfo
                return f"GET /v1/info answered a body that is not ServiceInfo: {exc}"

        answers = await asyncio.gather(*(one(s) for s in STAGE_SERVICES))
        return dict(zip(STAGE_SERVICES, answers))

    async def aclose(self) -> None:
        await asyncio.gather(*(client.aclose() for client in self.clients.values()))
