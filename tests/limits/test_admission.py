"""Admission control (shared.admission) and the stage-side drop of stale work (shared.service)."""

from __future__ import annotations

import asyncio

import httpx
import numpy as np
import pytest
from fastapi import APIRouter
from prometheus_client import CollectorRegistry, generate_latest

from shared.admission import Admission, AdmissionMetrics
from shared.service import create_service_app
from shared.settings import Settings
from shared.tensors import encode_array


class Gate:
    """An ASGI app whose POSTs wait until `release` is set; GETs answer at once."""

    def __init__(self):
        self.release = asyncio.Event()
        self.entered = 0

    async def __call__(self, scope, receive, send):
        if scope["method"] == "POST":
            self.entered += 1
            await self.release.wait()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})


async def _until(condition, timeout_s: float = 5.0) -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while not condition():
        assert loop.time() < end, "condition not reached"
        await asyncio.sleep(0.01)


def _admission(gate, in_flight=1, queue=1):
    registry = CollectorRegistry()
    return Admission(gate, in_flight, queue, 3, AdmissionMetrics(registry, "test")), registry


def test_excess_gets_503_with_retry_after_at_once_and_the_admitted_finish():
    async def scenario():
        gate = Gate()
        app, registry = _admission(gate)
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as client:
            first = asyncio.create_task(client.post("/work"))
            await _until(lambda: gate.entered == 1)
            second = asyncio.create_task(client.post("/work"))
            await _until(lambda: app.queued == 1)
            third = await client.post("/work")           # queue full: refused without waiting
            assert third.status_code == 503 and third.headers["retry-after"] == "3"
            assert third.json()["error"] == "overloaded"
            assert (await client.get("/healthz")).status_code == 200   # GETs are never queued
            assert b'reoi_queued{service="test"} 1.0' in generate_latest(registry)
            gate.release.set()
            assert [(await t).status_code for t in (first, second)] == [200, 200]
        assert app.in_flight == 0 and app.queued == 0 and gate.entered == 2

    asyncio.run(scenario())


def test_a_queued_request_whose_deadline_passes_is_refused():
    async def scenario():
        gate = Gate()
        app, _ = _admission(gate)
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as client:
            from shared import deadlines

            first = asyncio.create_task(client.post("/work"))
            await _until(lambda: gate.entered == 1)
            tokens = deadlines.start(30.0)   # 30 ms of budget for the next request
            try:
                late = await client.post("/work")
            finally:
                deadlines.reset(tokens)
            assert late.status_code == 503 and "deadline" in late.json()["detail"][0]["message"]
            assert app.queued == 0
            gate.release.set()
            assert (await first).status_code == 200
        assert app.in_flight == 0

    asyncio.run(scenario())


def test_a_stage_drops_work_whose_deadline_passed():
    calls = []
    router = APIRouter()

    @router.post("/v1/work")
    def work(body: dict) -> dict:
        calls.append(body)
        return {"done": True}

    class Backend:
        name, model = "fake", None

    app = create_service_app("depth", Settings(), lambda s: Backend(), router)
    app.state.backend = Backend()
    from fastapi.testclient import TestClient

    from tests.auth_fixtures import SERVICE_HEADERS

    with TestClient(app, headers=SERVICE_HEADERS) as client:
        assert client.post("/v1/work", json={"a": 1}).status_code == 200
        stale = client.post("/v1/work", json={"a": 2}, headers={"X-Request-Deadline": "0"})
        assert stale.status_code == 503 and "deadline" in stale.text
    assert calls == [{"a": 1}], "the stale request never reached the route"


def test_a_request_whose_caller_left_while_it_queued_is_dropped_before_its_work():
    """shared.service.drop_abandoned_work: asked only of a request that waited for its admission slot (one that
    did not wait had its caller sending the last byte just now)."""
    from tests.auth_fixtures import SERVICE_HEADERS

    release, calls = asyncio.Event(), []
    router = APIRouter()

    @router.post("/v1/work")
    async def work(body: dict) -> dict:
        calls.append(body["n"])
        if body["n"] == 1:
            await release.wait()
        return {"done": body["n"]}

    class Backend:
        name, model = "fake", None

    app = create_service_app("depth", Settings(max_in_flight=1, max_queue=4), lambda s: Backend(), router)
    app.state.backend = Backend()
    headers = [(k.lower().encode(), v.encode()) for k, v in SERVICE_HEADERS.items()] + [
        (b"content-type", b"application/json")]

    async def post(n: int, gone: bool) -> int:
        """POST {"n": n}; with `gone`, every receive after the body says the caller disconnected."""
        body, sent, status = b'{"n": %d}' % n, [False], []

        async def receive():
            if not sent[0]:
                sent[0] = True
                return {"type": "http.request", "body": body, "more_body": False}
            if gone:
                return {"type": "http.disconnect"}
            await asyncio.Event().wait()

        async def send(message):
            if message["type"] == "http.response.start":
                status.append(message["status"])

        scope = {"type": "http", "asgi": {"version": "3.0", "spec_version": "2.3"}, "http_version": "1.1",
                 "method": "POST", "scheme": "http", "path": "/v1/work", "raw_path": b"/v1/work", "query_string": b"",
                 "headers": headers + [(b"content-length", str(len(body)).encode())], "client": ("127.0.0.1", 1),
                 "server": ("127.0.0.1", 2), "root_path": ""}
        await app(scope, receive, send)
        return status[0]

    async def scenario():
        first = asyncio.create_task(post(1, gone=False))
        await _until(lambda: calls == [1])
        queued = asyncio.create_task(post(2, gone=True))
        await asyncio.sleep(0.05)
        release.set()
        assert await first == 200 and await queued == 503
        assert await post(3, gone=True) == 200   # did not wait: not asked, worked on

    asyncio.run(scenario())
    assert calls == [1, 3], "the abandoned request never reached the route"


def test_stage_batches_are_capped_before_decoding():
    from services.depth.serving import DepthServing
    from services.world_model.serving import WorldModelServing
    from shared.contracts import DepthRequest, RolloutRequest
    from shared.service import BadInput

    images = encode_array(np.zeros((3, 64, 64, 3), np.uint8))
    with pytest.raises(BadInput) as err:
        DepthServing(backend=None, max_images=2).estimate(DepthRequest(images=images))
    assert err.value.field == "images" and "limit of 2" in err.value.message
    plans = encode_array(np.zeros((4, 5, 4), np.float32))
    with pytest.raises(BadInput) as err:
        WorldModelServing(backend=None, max_frames=19).rollout(RolloutRequest(observations=images, plans=plans))
    assert err.value.field == "plans" and "20 plan steps" in err.value.message
