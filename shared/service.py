"""What every service has in common: app factory, readiness, metrics, request ids and error shapes.

A service is `create_service_app(name, settings, load_backend, router)`. The backend loads in a
background thread started by the lifespan, so `/healthz` answers at once and `/readyz` answers 503
until the backend is loaded (or names the error if loading failed). Routes reach the backend through
the `get_backend` dependency, which tests can override.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from contextlib import asynccontextmanager
from typing import Any, Awaitable, Callable, Protocol

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.routing import APIRoute
from prometheus_client import (
    CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Histogram, PlatformCollector, ProcessCollector, generate_latest,
)
from starlette.datastructures import Headers, MutableHeaders
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from shared.auth import BEARER_DOC, Authenticator, AuthGuard, Policy
from shared import deadlines
from shared.admission import QUEUED, Admission, AdmissionMetrics
from shared.contracts import ErrorDetail, ErrorResponse, Readiness, ServiceInfo, TensorInfo
from shared.logs import REQUEST_ID_HEADER, accept_request_id, configure_logging, reset_request_id, set_request_id
from shared.malloc import keep_large_blocks
from shared.native_threads import set_native_threads
from shared.routes import TensorRoute
from shared.settings import Settings
from shared.spec import TaskSpec, spec_of
from shared.tensors import Tensor, TensorDecodeError
from shared.tracing import configure_tracing


# The error answers every stage route documents in its OpenAPI (`responses=` of its route).
ERROR_RESPONSES: dict[int | str, dict] = {
    401: {"model": ErrorResponse, "description": "no valid bearer credential (WWW-Authenticate: Bearer)"},
    413: {"model": ErrorResponse, "description": "request body too large"},
    422: {"model": ErrorResponse, "description": "invalid request: `detail` names each bad field"},
    503: {"model": ErrorResponse, "description": "backend not loaded yet, overloaded (Retry-After), or the deadline "
          "passed / the caller left"},
}
# What a service's GET /v1/info lists: (inputs, outputs) of its main operation, for the spec it runs with.
InfoIO = Callable[[TaskSpec, Any], tuple[list[TensorInfo], list[TensorInfo]]]  # (spec, loaded backend or None)


class Backend(Protocol):
    name: str  # backend kind, e.g. "opencv"

    @property
    def model(self) -> str | None: ...


class BadInput(ValueError):
    """Raised by a backend or route for input that is well-formed JSON but unusable: a 422 naming `field`."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def check_batch(tensor: Tensor, field: str, dims: int, cap: int, what: str = "images") -> None:
    """Refuse (422) a tensor whose first `dims` dimensions multiply past `cap` (N images, or K x T frames),
    from its declared shape, before a byte of it is decoded (Python ints: no overflow)."""
    count = math.prod(tensor.shape[:dims])
    if count > cap:
        raise BadInput(field, f"{count} {what} exceed the limit of {cap} per request")


def _field_of(loc: tuple | list) -> str:
    parts = [str(p) for p in loc if p not in ("body",)]
    return ".".join(parts) or "body"


def error_response(status: int, error: str, details: list[ErrorDetail], request: Request) -> JSONResponse:
    body = ErrorResponse(error=error, detail=details, request_id=getattr(request.state, "request_id", None))
    return JSONResponse(status_code=status, content=body.model_dump())


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        details = [ErrorDetail(field=_field_of(e.get("loc", ())), message=str(e.get("msg", ""))) for e in exc.errors()]
        return error_response(422, "invalid request", details, request)

    @app.exception_handler(TensorDecodeError)
    async def _tensor(request: Request, exc: TensorDecodeError) -> JSONResponse:
        return error_response(422, "invalid request", [ErrorDetail(field=exc.field, message=exc.message)], request)

    @app.exception_handler(BadInput)
    async def _bad_input(request: Request, exc: BadInput) -> JSONResponse:
        return error_response(422, "invalid request", [ErrorDetail(field=exc.field, message=exc.message)], request)

    app.add_exception_handler(BodyTooLarge, too_large)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        """404, 405, 503 (and any other HTTPException) in the same ErrorResponse shape as 413 and 422."""
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        field = "path" if exc.status_code in (404, 405) else "service"
        answer = error_response(exc.status_code, detail, [ErrorDetail(field=field, message=f"{request.method} "
                                                                      f"{request.url.path}: {detail}")], request)
        for key, value in (exc.headers or {}).items():
            answer.headers[key] = value
        return answer


async def too_large(request: Request, exc: Exception) -> JSONResponse:
    return error_response(413, "request body too large", [ErrorDetail(field="body", message=str(exc.detail))], request)


def tensor_info(name: str, datatype: str, shape: list[int], description: str = "") -> TensorInfo:
    return TensorInfo(name=name, datatype=datatype, shape=shape, description=description)


def split_model(model: str | None) -> tuple[str | None, str | None]:
    """'world_model@3376' -> ('world_model', '3376'); no '@' -> (model, None)."""
    if not model:
        return None, None
    name, _, version = model.partition("@")
    return name, version or None


def service_info(name: str, ready: bool, backend_name: str | None, model: str | None, precision: str | None,
                 io: InfoIO, spec: TaskSpec, loaded: Any = None) -> ServiceInfo:
    """GET /v1/info's answer: `io(spec, loaded)` gives the service's (inputs, outputs) for its loaded backend (None
    while it loads); `model` is 'name@version'."""
    inputs, outputs = io(spec, loaded)
    model_name, model_version = split_model(model)
    return ServiceInfo(service=name, ready=ready, backend=backend_name, model_name=model_name,
                       model_version=model_version, precision=precision, inputs=inputs, outputs=outputs,
                       spec=spec.info())


def spec_mismatches(backend: Any, spec: TaskSpec) -> list[str]:
    """What a loaded backend reports does not fit `spec` (its `spec_mismatches(spec)`, if it has one)."""
    check = getattr(backend, "spec_mismatches", None)
    return list(check(spec)) if callable(check) else []


class ServiceMetrics:
    """Prometheus metrics in a registry of the app's own (several apps may live in one test process):
    every answer by route and status (4xx and 5xx included: a 413 or 422 is counted under its status),
    request latency, and the process (CPU, memory, open files) and platform (Python version)."""

    def __init__(self, service: str):
        self.registry = CollectorRegistry()
        ProcessCollector(registry=self.registry)
        PlatformCollector(registry=self.registry)
        self.requests = Counter("reoi_requests", "HTTP answers by route and status", ["service", "path", "status"],
                                registry=self.registry)
        self.latency = Histogram(
            "reoi_request_seconds", "HTTP request latency", ["service", "path"], registry=self.registry,
            buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10),
        )
        self.service = service


class BodyTooLarge(HTTPException):
    """Raised by RequestContext's `receive` once the body passes the limit (FastAPI re-raises HTTPExceptions)."""

    def __init__(self, limit: int, declared: int | None = None):
        said = f"{declared} bytes" if declared is not None else "the body"
        super().__init__(status_code=413, detail=f"{said} exceeds the limit of {limit} bytes")


class RequestContext:
    """Pure ASGI middleware on every route: the request id (from X-Request-ID or new; logged, echoed in the
    answer), the deadline (`shared.deadlines`: X-Request-Deadline or the default budget), the body-size limit
    (413: at once from Content-Length, else counted on the stream, chunked bodies included, and nothing is
    read past it) and the Prometheus request metrics.

    Not `@app.middleware("http")`: Starlette's BaseHTTPMiddleware runs the route in a second task and
    relays the request body and the answer through memory streams, 3-8 ms per multi-MB hop here."""

    def __init__(self, app: ASGIApp, service: str, max_body_bytes: int, metrics: ServiceMetrics,
                 default_deadline_ms: float = 60_000.0):
        self.app, self.service, self.max_body_bytes, self.metrics = app, service, max_body_bytes, metrics
        self.default_deadline_ms = default_deadline_ms

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        rid = accept_request_id(headers.get(REQUEST_ID_HEADER))  # invalid (charset, > 128 chars): a new one
        scope.setdefault("state", {})["request_id"] = rid  # request.state.request_id for the error handlers
        status = 500  # what an exception that escapes the app becomes
        started = False

        async def send_with_id(message: Message) -> None:
            nonlocal status, started
            if message["type"] == "http.response.start":
                status, started = message["status"], True
                MutableHeaders(scope=message)[REQUEST_ID_HEADER] = rid
            await send(message)

        received = 0

        async def receive_limited() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_body_bytes:
                    raise BodyTooLarge(self.max_body_bytes)
            return message

        token = set_request_id(rid)
        budget = deadlines.parse_budget_ms(headers.get(deadlines.DEADLINE_HEADER))
        deadline_tokens = deadlines.start(self.default_deadline_ms if budget is None else budget)
        start = time.perf_counter()
        try:
            length = headers.get("content-length")
            if length is not None and length.isdigit() and int(length) > self.max_body_bytes:
                await (await too_large(Request(scope), BodyTooLarge(self.max_body_bytes, int(length))))(scope, receive, send_with_id)
            else:
                try:
                    await self.app(scope, receive_limited, send_with_id)
                except BodyTooLarge as exc:  # raised outside a FastAPI route (which answers it itself)
                    if started:
                        raise
                    await (await too_large(Request(scope), exc))(scope, receive, send_with_id)
        finally:
            deadlines.reset(deadline_tokens)
            reset_request_id(token)
            path = getattr(scope.get("route"), "path", "unmatched")
            self.metrics.requests.labels(self.service, path, str(status)).inc()
            self.metrics.latency.labels(self.service, path).observe(time.perf_counter() - start)


async def drop_abandoned_work(request: Request) -> None:
    """Dependency of every route, run after the body is read and before the work: a request that waited in
    the admission queue (`shared.admission`) and whose caller has gone meanwhile is dropped (503), not computed
    for nobody. One that did not wait is not asked: its caller sent the last byte of its body just now, and
    the asking costs 0.05 ms a hop."""
    if request.scope.get("state", {}).get(QUEUED) and await request.is_disconnected():
        raise HTTPException(status_code=503, detail="the caller has gone")


async def drop_stale_work(request: Request) -> None:
    """Dependency of every stage route: as drop_abandoned_work, and work whose deadline has passed is dropped
    (503) before the backend is called. (The gateway instead escalates with reason "deadline", recorded.)"""
    try:
        deadlines.check("the backend call")
    except deadlines.DeadlinePassed as exc:
        raise HTTPException(status_code=503, detail=str(exc)) from None
    await drop_abandoned_work(request)


async def get_backend(request: Request) -> Any:
    """Dependency: the loaded backend, or a 503 while it is loading. (async: FastAPI runs a plain `def`
    dependency in a worker thread, a handoff of 0.06-0.1 ms per request for a lookup.)"""
    backend = getattr(request.app.state, "backend", None)
    if backend is None:
        raise HTTPException(status_code=503, detail="backend not loaded yet")
    return backend


def create_service_app(
    name: str,
    settings: Settings,
    load_backend: Callable[[Settings], Backend],
    router: APIRouter,
    description: str = "",
    robot_facing: bool = False,
    io: InfoIO | None = None,
    ready_check: Callable[[FastAPI], Awaitable[str | None]] | None = None,
    stage_readiness: Callable[[FastAPI], Awaitable[Readiness]] | None = None,
) -> FastAPI:
    """`robot_facing`: routes need a robot API key (the gateway); else the service token (a stage).
    `io` given: GET /v1/info lists those inputs/outputs. `ready_check(app)`: an extra readiness condition
    (None = ready, else why not), asked by /readyz once the backend is loaded. `stage_readiness(app)` replaces
    the /readyz body once this process itself is ready (the gateway's asks its stages and breakers). The spec
    (`settings.spec`) loads here, so a bad one stops the process at start-up; a backend that does not fit it is
    never made ready."""
    log = configure_logging(name, settings.log_level, settings.log_format)
    metrics = ServiceMetrics(name)
    spec = spec_of(settings)

    def _load(app: FastAPI) -> None:
        start = time.perf_counter()
        keep_large_blocks(settings.malloc_mmap_threshold_mb)  # before the backend's first allocations
        try:
            backend = load_backend(settings)
            set_native_threads(settings.native_threads)  # after the backend's imports: their libraries too
            mismatches = spec_mismatches(backend, spec)
            if mismatches:
                app.state.load_error = (f"backend {backend.name} ({backend.model}) does not fit spec {spec.name!r}: "
                                        + "; ".join(mismatches))
                log.error("%s", app.state.load_error)
                return
            app.state.backend = backend
            log.info("backend %s ready in %.1fs", app.state.backend.name, time.perf_counter() - start)
        except Exception as exc:  # noqa: BLE001 - reported through /readyz and the log
            app.state.load_error = f"{type(exc).__name__}: {exc}"
            log.error("backend failed to load: %s", app.state.load_error)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        app.state.backend = getattr(app.state, "backend", None)
        app.state.load_error = None
        if app.state.backend is None:
            threading.Thread(target=_load, args=(app,), name=f"{name}-load", daemon=True).start()
        yield
        if app.state.tracer_provider is not None:
            app.state.tracer_provider.shutdown()  # flushes the batched spans
        backend = app.state.backend
        if callable(aclose := getattr(backend, "aclose", None)):
            await aclose()
        elif callable(close := getattr(backend, "close", None)):
            close()

    app = FastAPI(title=f"reoi {name}", description=description, lifespan=lifespan, version="0.1.0")
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.spec = spec
    install_error_handlers(app)
    authenticator = Authenticator(settings.api_keys_file, settings.service_token_file)
    # readiness_checks: callables app -> the reason this process is not ready, or None (auth, decision log, ...)
    app.state.readiness_checks = [lambda app: authenticator.problem(robot_facing)]
    gateway = name == "gateway"
    # Middleware order, outermost first: RequestContext (request id, deadline, body limit, metrics) -> AuthGuard
    # (an unauthenticated request takes no queue slot) -> Admission (bounded in-flight + queue, 503 beyond).
    app.add_middleware(
        Admission, metrics=AdmissionMetrics(metrics.registry, name), retry_after_s=settings.retry_after_s,
        max_in_flight=settings.gateway_max_in_flight if gateway else settings.max_in_flight,
        max_queue=settings.gateway_max_queue if gateway else settings.max_queue,
    )
    app.add_middleware(AuthGuard, authenticator=authenticator, policy=Policy(robot_facing, settings.open_ops_endpoints))
    app.add_middleware(
        RequestContext, service=name, metrics=metrics, default_deadline_ms=settings.default_deadline_ms,
        max_body_bytes=int(min(settings.max_body_mb, settings.gateway_max_body_mb if gateway else math.inf) * 2**20),
    )
    app.state.tracer_provider = configure_tracing(app, name, settings)

    @app.get("/healthz", tags=["ops"])
    def read_health() -> dict:
        return {"service": name, "alive": True}

    async def readiness(app: FastAPI) -> Readiness:
        """Ready: the backend is loaded, and no readiness check (credentials, decision log, the spec's fit)
        names a problem; then the gateway's `stage_readiness` adds its stages' health."""
        backend = getattr(app.state, "backend", None)
        problems = [getattr(app.state, "load_error", None), *(check(app) for check in app.state.readiness_checks)]
        if backend is not None and ready_check is not None and not any(problems):
            problems.append(await ready_check(app))
        problems = [p for p in problems if p]
        body = Readiness(service=name, ready=backend is not None and not problems,
                         backend=getattr(backend, "name", None), model=getattr(backend, "model", None),
                         error="; ".join(problems) or None)
        if stage_readiness is not None and body.ready:
            body = await stage_readiness(app)
        return body

    @app.get("/readyz", tags=["ops"], response_model=Readiness, responses={503: {"model": Readiness}})
    async def read_ready(request: Request) -> Response:
        body = await readiness(request.app)
        content = body.model_dump(exclude={"stages"} if body.stages is None else None)  # stages: gateway only
        return JSONResponse(status_code=200 if body.ready else 503, content=content)

    app.state.readiness = readiness
    if io is not None:
        @app.get("/v1/info", tags=["ops"], response_model=ServiceInfo)
        async def read_info(request: Request) -> ServiceInfo:
            """What this process serves: backend, model, input and output shapes, and the spec it runs with."""
            ready = await readiness(request.app)
            backend = getattr(request.app.state, "backend", None)
            return service_info(name, ready.ready, ready.backend, ready.model, getattr(backend, "precision", None),
                                io, spec, backend if ready.ready else None)

    @app.get("/metrics", tags=["ops"])
    def read_metrics() -> Response:
        return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    if plain := [r.path for r in router.routes if isinstance(r, APIRoute) and not isinstance(r, TensorRoute)]:
        log.warning("routes %s take JSON only: their router lacks route_class=TensorRoute", plain)
    # BEARER_DOC documents the bearer scheme (AuthGuard enforces it); the other drops work nobody waits for
    app.include_router(router, dependencies=[BEARER_DOC, Depends(drop_abandoned_work if gateway else drop_stale_work)])
    logging.getLogger("uvicorn.access").setLevel(logging.WARNING)
    return app
