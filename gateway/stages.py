"""The five stage services as the gateway sees them: one async method per stage operation.

`Stages` is the interface the ReOI flow is written against; every method raises
`shared.client.StageError` on any failure (unreachable, timeout, non-2xx, a body the contract
rejects). `HttpStages` calls the services over HTTP; `gateway.local.LocalStages` calls their
serving classes in this process (no HTTP). `stage_infos` is what each stage's GET /v1/info says: its spec
(the gateway is not ready while one disagrees with its own), backend and model. Tests pass `transports` to replay recorded responses.
`InstrumentedStages` wraps either with the gateway's stage metrics and trace spans.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any, Protocol

import httpx

from shared.auth import read_service_token
from gateway.breakers import Breaker
from gateway.metrics import GatewayMetrics
from shared.client import ServiceClient
from shared.contracts import (
    DepthRequest, DepthResponse, DistractorRequest, DistractorResponse, InpaintRequest, InpaintResponse,
    Readiness, RolloutRequest, RolloutResponse, SegmentRequest, SegmentResponse, ServiceInfo, StageHealth,
    VerifyRequest,
    VerifyResponse,
)
from shared.settings import Settings
from shared.tracing import stage_span

STAGE_SERVICES = ("world_model", "segmentation", "inpainting", "depth", "verifier")
READYZ_TIMEOUT_S = 1.0  # a stage that cannot say whether it is ready within this is not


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

    async def stage_infos(self) -> dict[str, ServiceInfo | str]:
        """Each stage service's GET /v1/info (its spec, backend and model), or why it could not be read, keyed by
        service name."""
        ...


class HttpStages:
    """The stages over HTTP at settings.<service>_url, each call bounded by settings.stage_timeout_s and the
    request's deadline, behind a circuit breaker per service (`gateway.breakers`), and authenticated with the
    service token of settings.service_token_file (read once, here: a missing or unusable file raises
    CredentialError, which the gateway's /readyz reports)."""

    name = "http"
    model = None

    def __init__(self, settings: Settings, transports: dict[str, httpx.AsyncBaseTransport] | None = None):
        transports = transports or {}
        unknown = set(transports) - set(STAGE_SERVICES)
        if unknown:
            raise ValueError(f"transports for unknown services {sorted(unknown)}; known: {', '.join(STAGE_SERVICES)}")
        token = read_service_token(settings.service_token_file)
        self.clients = {
            service: ServiceClient(service, settings.url_of(service), settings.stage_timeout_s, transports.get(service),
                                   token=token, encoding=settings.stage_encoding)
            for service in STAGE_SERVICES
        }
        for client in self.clients.values():
            client.max_answer_bytes = int(settings.max_answer_mb * 2**20)
        self.breakers = {s: Breaker(s, settings.breaker_failures, settings.breaker_open_s) for s in STAGE_SERVICES}
        self.readiness_cache_s = settings.readiness_cache_s
        self._readiness: tuple[float, dict[str, Readiness]] | None = None

    def check_available(self, services: tuple[str, ...]) -> None:
        """StageUnavailable at once if any of `services` has its breaker open: a request that needs it
        escalates before calling anything."""
        for service in services:
            self.breakers[service].refuse_if_open()

    async def _post(self, service: str, path: str, request, response_model):
        async with self.breakers[service].guard():
            return await self.clients[service].post(path, request, response_model)

    async def rollout(self, request: RolloutRequest) -> RolloutResponse:
        return await self._post("world_model", "/v1/rollout", request, RolloutResponse)

    async def segment(self, request: SegmentRequest) -> SegmentResponse:
        return await self._post("segmentation", "/v1/segment", request, SegmentResponse)

    async def inpaint(self, request: InpaintRequest) -> InpaintResponse:
        return await self._post("inpainting", "/v1/inpaint", request, InpaintResponse)

    async def depth(self, request: DepthRequest) -> DepthResponse:
        return await self._post("depth", "/v1/depth", request, DepthResponse)

    async def distractors(self, request: DistractorRequest) -> DistractorResponse:
        return await self._post("verifier", "/v1/distractors", request, DistractorResponse)

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        return await self._post("verifier", "/v1/verify", request, VerifyResponse)

    async def readiness(self, max_age_s: float = 0.0) -> dict[str, Readiness]:
        """Each stage's /readyz (1 s timeout each, asked concurrently); an answer younger than `max_age_s`
        is reused, so a polled gateway /readyz does not multiply the load on the stages."""
        now = time.monotonic()
        if self._readiness is not None and now - self._readiness[0] < max_age_s:
            return self._readiness[1]

        async def one(service: str) -> Readiness:
            try:
                answer = await asyncio.wait_for(self.clients[service].get_json("/readyz"), READYZ_TIMEOUT_S)
                return Readiness.model_validate(answer["body"])
            except Exception as exc:  # noqa: BLE001 - unreachable or garbage: reported, not raised
                return Readiness(service=service, ready=False, error=f"{type(exc).__name__}: {exc}"[:300])

        answers = dict(zip(STAGE_SERVICES, await asyncio.gather(*(one(s) for s in STAGE_SERVICES))))
        self._readiness = (time.monotonic(), answers)
        return answers

    async def health(self) -> dict[str, StageHealth]:
        """Readiness (cached for settings.readiness_cache_s) and breaker of every stage."""
        answers = await self.readiness(self.readiness_cache_s)
        return {s: self.breakers[s].health(answers[s].ready, answers[s].error) for s in STAGE_SERVICES}

    async def stage_infos(self) -> dict[str, ServiceInfo | str]:
        async def one(service: str) -> ServiceInfo | str:
            try:
                answer = await asyncio.wait_for(self.clients[service].get_json("/v1/info"), READYZ_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - unreachable: reported, not raised
                return f"GET /v1/info failed: {type(exc).__name__}: {exc}"
            if answer["status"] != 200:
                return f"GET /v1/info answered {answer['status']}"
            try:
                return ServiceInfo.model_validate(answer["body"])
            except Exception as exc:  # noqa: BLE001 - a body that is not ServiceInfo
                return f"GET /v1/info answered a body that is not ServiceInfo: {exc}"

        answers = await asyncio.gather(*(one(s) for s in STAGE_SERVICES))
        return dict(zip(STAGE_SERVICES, answers))

    async def aclose(self) -> None:
        await asyncio.gather(*(client.aclose() for client in self.clients.values()))


# operation (a Stages method) -> the stage service that answers it
OPERATIONS = {"rollout": "world_model", "segment": "segmentation", "inpaint": "inpainting", "depth": "depth",
              "distractors": "verifier", "verify": "verifier"}


class InstrumentedStages:
    """Any Stages, each call timed (`reoi_stage_seconds`), its failures counted by reason code
    (`reoi_stage_errors_total`) and, with tracing on, wrapped in a span carrying the request id
    (`shared.tracing.stage_span`). Everything else (readiness, health, breakers, ...) is the wrapped one's."""

    def __init__(self, stages: Stages, metrics: GatewayMetrics, tracer_provider: Any = None):
        self.stages, self.metrics, self.tracer_provider = stages, metrics, tracer_provider

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stages, name)

    async def _call(self, operation: str, request: Any) -> Any:
        stage = OPERATIONS[operation]
        start = time.perf_counter()
        try:
            with stage_span(self.tracer_provider, stage, operation):
                return await getattr(self.stages, operation)(request)
        except Exception as exc:  # a cancelled call (another stage failed first) is not this stage's error
            self.metrics.stage_errors.labels(stage, operation, getattr(exc, "code", "gateway_error")).inc()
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
