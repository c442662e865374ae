"""What an operator sees: Prometheus metrics of decisions and stage calls, JSON logs, optional tracing."""

from __future__ import annotations

import json
import logging
import re

import httpx
import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from gateway.stages import HttpStages
from shared.logs import configure_logging, reset_request_id, set_request_id
from shared.settings import Settings
from tests.auth_fixtures import ROBOT_HEADERS, ROBOT_NAME
from tests.gateway.fakes import FakeStages, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2


def _body(**fields) -> dict:
    return {"observation": observation_png(), "plans": PLANS, **fields}


def _sample(metrics: str, name: str, **labels) -> float | None:
    """The value of the sample `name{labels}` in Prometheus text (labels in any order), or None."""
    for line in metrics.splitlines():
        match = re.match(rf"^{name}(?:{{(.*)}})? (\S+)$", line)
        if match and dict(re.findall(r'(\w+)="([^"]*)"', match.group(1) or "")) == labels:
            return float(match.group(2))
    return None


def test_decisions_are_counted_by_mode_decision_reason_code_and_client(tmp_path):
    """client: the name of the robot key that authenticated the request."""
    app = create_app(Settings(record_dir=tmp_path), stages=FakeStages())
    with TestClient(app, headers=ROBOT_HEADERS) as client:
        assert client.post("/v1/select", json=_body()).json()["decision"] == "execute"
        assert client.post("/v1/select", json=_body(mode="direct")).status_code == 200
        metrics = client.get("/metrics").text
    assert _sample(metrics, "reoi_decisions_total", mode="reoi", decision="execute", reason="verified",
                   client=ROBOT_NAME) == 1.0
    assert _sample(metrics, "reoi_decisions_total", mode="direct", decision="execute", reason="verified",
                   client=ROBOT_NAME) == 1.0


def test_stage_latency_and_errors_are_measured_around_each_call(tmp_path):
    app = create_app(Settings(record_dir=tmp_path), stages=FakeStages(fail="depth"))
    with TestClient(app, headers=ROBOT_HEADERS) as client:
        answer = client.post("/v1/select", json=_body()).json()
        metrics = client.get("/metrics").text
    assert answer["decision"] == "escalate"
    assert _sample(metrics, "reoi_decisions_total", mode="reoi", decision="escalate", reason="stage_failed",
                   client=ROBOT_NAME) == 1.0
    assert _sample(metrics, "reoi_stage_errors_total", stage="depth", operation="depth", code="stage_failed") == 1.0
    assert _sample(metrics, "reoi_stage_seconds_count", stage="world_model", operation="rollout") >= 1.0
    assert _sample(metrics, "reoi_stage_seconds_count", stage="depth", operation="depth") == 1.0
    assert _sample(metrics, "reoi_stage_errors_total", stage="world_model", operation="rollout",
                   code="stage_failed") is None


def test_4xx_answers_and_process_metrics_are_served(tmp_path):
    app = create_app(Settings(record_dir=tmp_path, max_body_mb=0.5), stages=FakeStages())
    with TestClient(app, headers=ROBOT_HEADERS) as client:
        assert client.post("/v1/select", json=_body(mode="dream")).status_code == 422
        assert client.post("/v1/select", json=_body(), headers={"Authorization": "Bearer wrong"}).status_code == 401
        big = b"{" + b" " * 2**20 + b"}"
        assert client.post("/v1/select", content=big, headers={"content-type": "application/json"}).status_code == 413
        metrics = client.get("/metrics").text
    assert _sample(metrics, "reoi_requests_total", service="gateway", path="/v1/select", status="422") == 1.0
    assert _sample(metrics, "reoi_requests_total", service="gateway", path="unmatched", status="401") == 1.0
    assert _sample(metrics, "reoi_requests_total", service="gateway", path="unmatched", status="413") == 1.0
    assert _sample(metrics, "process_resident_memory_bytes") > 0
    assert re.search(r"^python_info\{", metrics, re.M)
    assert "reoi_decisions_total{" not in metrics, "a rejected request is no decision"


def test_json_logs_carry_the_request_id():
    log = configure_logging("gateway", "info", "json")
    try:
        handler = next(h for h in logging.getLogger().handlers if getattr(h, "_reoi", False))
        token = set_request_id("a1b2c3")
        try:
            record = log.makeRecord(log.name, logging.WARNING, __file__, 1, "escalating: %s", ("depth",), None)
            assert handler.filter(record)
        finally:
            reset_request_id(token)
        line = json.loads(handler.format(record))
    finally:
        configure_logging("gateway", "info", "text")
    assert line["request_id"] == "a1b2c3" and line["message"] == "escalating: depth"
    assert line["service"] == "gateway" and line["level"] == "WARNING" and line["logger"] == "reoi.gateway"
    assert "time" in line


def test_the_app_logs_in_the_format_its_settings_name(tmp_path):
    from pythonjsonlogger.json import JsonFormatter

    def formatter():
        return next(h for h in logging.getLogger().handlers if getattr(h, "_reoi", False)).formatter

    try:
        create_app(Settings(record_dir=tmp_path, log_format="json"), stages=FakeStages())
        assert isinstance(formatter(), JsonFormatter)
    finally:
        create_app(Settings(record_dir=tmp_path), stages=FakeStages())
    assert not isinstance(formatter(), JsonFormatter)


def test_an_unknown_log_format_is_refused():
    with pytest.raises(ValueError, match="json"):
        Settings(log_format="xml")


# ---- OpenTelemetry (the `otel` extra) ----------------------------------------------------------


@pytest.fixture
def spans():
    memory = pytest.importorskip("opentelemetry.sdk.trace.export.in_memory_span_exporter")
    return memory.InMemorySpanExporter()


def test_tracing_is_off_by_default(tmp_path):
    assert create_app(Settings(record_dir=tmp_path), stages=FakeStages()).state.tracer_provider is None


def test_a_span_per_stage_call_with_the_request_id(tmp_path, spans):
    from shared.tracing import configure_tracing

    app = create_app(Settings(record_dir=tmp_path), stages=FakeStages(fail="verifier"))
    app.state.tracer_provider = configure_tracing(app, "gateway", app.state.settings, exporter=spans)
    with TestClient(app, headers=ROBOT_HEADERS) as client:
        client.post("/v1/select", json=_body(), headers={"X-Request-ID": "trace-me-1"})
        client.get("/healthz")
    finished = spans.get_finished_spans()
    stage_spans = {s.name: s for s in finished if "reoi.stage" in s.attributes}
    assert {"world_model rollout", "segmentation segment", "depth depth", "verifier distractors"} <= set(stage_spans)
    assert all(s.attributes["reoi.request_id"] == "trace-me-1" for s in stage_spans.values())
    failed = stage_spans["verifier distractors"]
    assert failed.status.status_code.name == "ERROR"
    server = [s for s in finished if s.attributes.get("reoi.request_id") == "trace-me-1" and s.parent is None]
    assert server and all(s.context.trace_id == server[0].context.trace_id for s in stage_spans.values())
    assert not any("healthz" in s.name for s in finished), "probes make no spans"


def test_stage_calls_carry_the_trace_context(tmp_path, spans):
    from shared.tracing import configure_tracing

    seen: list[httpx.Headers] = []

    def answer(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers)
        return httpx.Response(503, json={"detail": "down"})

    settings = Settings(record_dir=tmp_path)
    stages = HttpStages(settings, transports={"world_model": httpx.MockTransport(answer)})
    app = create_app(settings, stages=stages)
    app.state.tracer_provider = configure_tracing(app, "gateway", settings, exporter=spans)
    with TestClient(app, headers=ROBOT_HEADERS) as client:
        client.post("/v1/select", json=_body(mode="direct"))
    assert seen, "the stage was called"
    match = re.fullmatch(r"00-([0-9a-f]{32})-([0-9a-f]{16})-[0-9a-f]{2}", seen[0]["traceparent"])
    (rollout,) = [s for s in spans.get_finished_spans() if s.name == "world_model rollout"]
    assert match and (int(match.group(1), 16), int(match.group(2), 16)) == (rollout.context.trace_id,
                                                                           rollout.context.span_id)
