"""Optional OpenTelemetry tracing (settings.otel_exporter; the `otel` extra). Off by default.

When on, every app gets a server span per request (opentelemetry-instrumentation-fastapi, with the
`X-Request-ID` as the `reoi.request_id` attribute), the gateway one child span per stage call
(`stage_span`, attributes `reoi.request_id`, `reoi.stage`, `reoi.operation`), and the gateway's calls
carry the W3C `traceparent` header, so each service's span joins the gateway's trace. Each app has a
tracer provider of its own (several apps may live in one test process). opentelemetry is imported
only here and only when an exporter is set.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager, nullcontext
from typing import Any, Iterator

from shared.logs import REQUEST_ID_HEADER, current_request_id
from shared.settings import Settings

UNTRACED = "healthz,readyz,metrics"  # probes and scrapes make no spans


def _exporter(settings: Settings) -> Any:
    if settings.otel_exporter == "console":
        from opentelemetry.sdk.trace.export import ConsoleSpanExporter

        return ConsoleSpanExporter()
    from opentelemetry.exporter.otlp.proto.http.trace_exporter import OTLPSpanExporter

    return OTLPSpanExporter(endpoint=settings.otel_endpoint) if settings.otel_endpoint else OTLPSpanExporter()


def _request_id_hook(span: Any, scope: dict) -> None:
    if span is not None and span.is_recording():
        for key, value in scope.get("headers", []):
            if key.decode("latin-1").lower() == REQUEST_ID_HEADER.lower():
                span.set_attribute("reoi.request_id", value.decode("latin-1"))


def configure_tracing(app: Any, service: str, settings: Settings, exporter: Any = None) -> Any:
    """Instrument `app` (before it starts) and -> its tracer provider, or None when tracing is off.

    `exporter` (e.g. the SDK's InMemorySpanExporter in tests) overrides settings and exports each span as
    it ends; otherwise spans are batched to the settings' exporter."""
    if exporter is None and settings.otel_exporter == "none":
        return None
    from opentelemetry.instrumentation.fastapi import FastAPIInstrumentor
    from opentelemetry.sdk.resources import Resource
    from opentelemetry.sdk.trace import TracerProvider
    from opentelemetry.sdk.trace.export import BatchSpanProcessor, SimpleSpanProcessor

    provider = TracerProvider(resource=Resource.create({"service.name": f"reoi-{service}"}))
    provider.add_span_processor(SimpleSpanProcessor(exporter) if exporter is not None
                                else BatchSpanProcessor(_exporter(settings)))
    FastAPIInstrumentor.instrument_app(  # one span per request, without the ASGI receive/send sub-spans
        app, tracer_provider=provider, excluded_urls=UNTRACED, server_request_hook=_request_id_hook,
        exclude_spans=["receive", "send"])
    return provider


@contextmanager
def _span(provider: Any, stage: str, operation: str) -> Iterator[None]:
    from opentelemetry.trace import Status, StatusCode

    tracer = provider.get_tracer("reoi.gateway")
    with tracer.start_as_current_span(f"{stage} {operation}", record_exception=True) as span:
        span.set_attributes({"reoi.request_id": current_request_id() or "-", "reoi.stage": stage,
                             "reoi.operation": operation})
        try:
            yield
        except Exception as exc:
            span.set_status(Status(StatusCode.ERROR, type(exc).__name__))
            raise


def stage_span(provider: Any, stage: str, operation: str) -> Any:
    """A context manager around one stage call: a span when `provider` is set, else nothing."""
    return nullcontext() if provider is None else _span(provider, stage, operation)


def inject_trace_context(headers: dict[str, str]) -> None:
    """Add `traceparent` for the current span to outgoing `headers` (nothing unless tracing was set up)."""
    propagate = sys.modules.get("opentelemetry.propagate")
    if propagate is not None:
        propagate.inject(headers)
