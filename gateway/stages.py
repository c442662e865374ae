"""The five stage services as the gateway sees them: one async method per stage operation.

`Stages` is the interface the ReOI flow is written against; every method raises
`shared.client.StageError` on any failure (unreachable, timeout, non-2xx, a body the contract
rejects). `HttpStages` calls the services over HTTP; `reoi.inprocess.LocalStages` calls their
serving classes in this process (no HTTP). Tests pass `transports` to replay recorded responses.
`InstrumentedStages` wraps either with the gateway's stage metrics and trace spans.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any, Protocol

import httpx

from gateway.metrics import GatewayMetrics
from shared.client import ServiceClient
from shared.contracts import (
    DepthRequest, DepthResponse, DistractorRequest, DistractorResponse, InpaintRequest, InpaintResponse,
    Readiness, RolloutRequest, RolloutResponse, SegmentRequest, SegmentResponse, VerifyRequest, VerifyResponse,
)
from shared.settings import Settings
from shared.tracing import stage_span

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

    async def aclose(self) -> None:
        await asyncio.gather(*(client.aclose() for client in self.clients.values()))


# operation (a Stages method) -> the stage service that answers it
OPERATIONS = {"rollout": "world_model", "segment": "segmentation", "inpaint": "inpainting", "depth": "depth",
              "distractors": "verifier", "verify": "verifier"}


class InstrumentedStages:
    """Any Stages, each call timed (`reoi_stage_seconds`), its failures counted (`reoi_stage_errors_total`)
    and, with tracing on, wrapped in a span carrying the request id (`shared.tracing.stage_span`)."""

    def __init__(self, stages: Stages, metrics: GatewayMetrics, tracer_provider: Any = None):
        self.stages, self.metrics, self.tracer_provider = stages, metrics, tracer_provider
        self.name, self.model = stages.name, stages.model

    async def _call(self, operation: str, request: Any) -> Any:
        stage = OPERATIONS[operation]
        start = time.perf_counter()
        try:
            with stage_span(self.tracer_provider, stage, operation):
                return await getattr(self.stages, operation)(request)
        except Exception:  # a cancelled call (another stage failed first) is not this stage's error
            self.metrics.stage_errors.labels(stage, operation).inc()
            raise
        finally:
            self.metrics.stage_latency.labels(stage, operation).observe(time.perf_counter() - start)

    async def rollout(self, request: RolloutRequest) -> RolloutResponse:
        return await self._call("rollout", request)

    async def segment(self, request: SegmentRequest) -> SegmentResponse:
        return await self._call("segment", request)

    async def inpaint(self, request: InpaintRequest) -> InpaintResponse:
        return await self._call("inpaint", request)

    async def depth(self, request: DepthRequest) -> DepthResponse:
        return await self._call("depth", request)

    async def distractors(self, request: DistractorRequest) -> DistractorResponse:
        return await self._call("distractors", request)

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        return await self._call("verify", request)

    async def readiness(self) -> dict[str, Readiness]:
        return await self.stages.readiness()
