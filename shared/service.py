"""What every service has in common: app factory, readiness, metrics, request ids and error shapes.

A service is `create_service_app(name, settings, load_backend, router)`. The backend loads in a
background thread started by the lifespan, so `/healthz` answers at once and `/readyz` answers 503
until the backend is loaded (or names the error if loading failed). Routes reach the backend through
the `get_backend` dependency, which tests can override.
"""

from __future__ import annotations

import logging
import threading
import time
from contextlib import asynccontextmanager
from typing import Any, Callable, Protocol

from fastapi import APIRouter, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from prometheus_client import (
    CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Histogram, PlatformCollector, ProcessCollector, generate_latest,
)
from starlette.datastructures import Headers, MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from shared.contracts import ErrorDetail, ErrorResponse, Readiness
from shared.logs import REQUEST_ID_HEADER, configure_logging, new_request_id, reset_request_id, set_request_id
from shared.settings import Settings
from shared.tensors import TensorDecodeError
from shared.tracing import configure_tracing


# The error answers every stage route documents in its OpenAPI (`responses=` of its route).
ERROR_RESPONSES: dict[int | str, dict] = {
    413: {"model": ErrorResponse}, 422: {"model": ErrorResponse}, 503: {"description": "backend not loaded yet"},
}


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


class RequestContext:
    """Pure ASGI middleware on every route: the request id (from X-Request-ID or new; logged, echoed in the
    answer), the body-size limit (413 before the body is read) and the Prometheus request metrics.

    Not `@app.middleware("http")`: Starlette's BaseHTTPMiddleware runs the route in a second task and
    relays the request body and the answer through memory streams, 3-8 ms per multi-MB hop here."""

    def __init__(self, app: ASGIApp, service: str, max_body_bytes: int, metrics: ServiceMetrics):
        self.app, self.service, self.max_body_bytes, self.metrics = app, service, max_body_bytes, metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        rid = headers.get(REQUEST_ID_HEADER) or new_request_id()
        scope.setdefault("state", {})["request_id"] = rid  # request.state.request_id for the error handlers
        status = 500  # what an exception that escapes the app becomes

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                MutableHeaders(scope=message)[REQUEST_ID_HEADER] = rid
            await send(message)

        token = set_request_id(rid)
        start = time.perf_counter()
        try:
            length = headers.get("content-length")
            if length is not None and length.isdigit() and int(length) > self.max_body_bytes:
                detail = ErrorDetail(field="body", message=f"{length} bytes exceeds the limit of {self.max_body_bytes}")
                await error_response(413, "request body too large", [detail], Request(scope))(scope, receive, send_with_id)
            else:
                await self.app(scope, receive, send_with_id)
        finally:
            reset_request_id(token)
            path = getattr(scope.get("route"), "path", "unmatched")
            self.metrics.requests.labels(self.service, path, str(status)).inc()
            self.metrics.latency.labels(self.service, path).observe(time.perf_counter() - start)


def get_backend(request: Request) -> Any:
    """Dependency: the loaded backend, or a 503 while it is loading."""
    backend = getattr(request.app.state, "backend", None)
    if backend is None:
        from fastapi import HTTPException

        raise HTTPException(status_code=503, detail="backend not loaded yet")
    return backend


def create_service_app(
    name: str,
    settings: Settings,
    load_backend: Callable[[Settings], Backend],
    router: APIRouter,
    description: str = "",
) -> FastAPI:
    log = configure_logging(name, settings.log_level, settings.log_format)
    metrics = ServiceMetrics(name)

    def _load(app: FastAPI) -> None:
        start = time.perf_counter()
        try:
            app.state.backend = load_backend(settings)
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
    install_error_handlers(app)
    app.add_middleware(RequestContext, service=name, max_body_bytes=int(settings.max_body_mb * 2**20), metrics=metrics)
    app.state.tracer_provider = configure_tracing(app, name, settings)

    @app.get("/healthz", tags=["ops"])
    def read_health() -> dict:
        return {"service": name, "alive": True}

    @app.get("/readyz", tags=["ops"], response_model=Readiness, responses={503: {"model": Readiness}})
    def read_ready(request: Request) -> Response:
        backend = getattr(request.app.state, "backend", None)
        body = Readiness(
            service=name, ready=backend is not None,
            backend=getattr(backend, "name", None), model=getattr(backend, "model", None),
            error=getattr(request.app.state, "load_error", None),
        )
        return JSONResponse(status_code=200 if body.ready else 503, content=body.model_dump())

    @app.get("/metrics", tags=["ops"])
    def read_metrics() -> Response:
        return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    app.include_router(router)
    logging.getLogger("uvicorn.access").setLevel(logging.WARNING)
    return app
