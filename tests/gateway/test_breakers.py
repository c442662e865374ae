"""Circuit breakers per stage (gateway.breakers): unit tests on a fake clock, then the gateway's answers,
/readyz and metrics while a stage keeps failing."""

from __future__ import annotations

import asyncio

import httpx
import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from gateway.breakers import Breaker, StageUnavailable
from gateway.stages import HttpStages
from shared.client import DeadlineExceeded, StageError
from shared.settings import Settings
from tests.auth_fixtures import ROBOT_HEADERS
from tests.gateway.fakes import FakeStages, fake_transports, observation_png


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


async def _call(breaker: Breaker, error: Exception | None = None) -> None:
    async with breaker.guard():
        if error is not None:
            raise error


def _run(breaker, error=None):
    asyncio.run(_call(breaker, error))


def test_opens_after_n_failures_then_half_open_probe_closes_it():
    clock = Clock()
    breaker = Breaker("depth", failures=2, open_s=5.0, clock=clock)
    for _ in range(2):
        with pytest.raises(StageError):
            _run(breaker, StageError("depth", "down"))
    assert breaker.state == "open"
    with pytest.raises(StageUnavailable):
        _run(breaker)
    assert breaker.rejected == 1
    clock.now += 5.0
    assert breaker.state == "half_open"
    _run(breaker)             # the probe succeeds
    assert breaker.state == "closed" and breaker.consecutive_failures == 0


def test_a_failed_probe_opens_it_again_and_only_one_probe_runs():
    clock = Clock()
    breaker = Breaker("verifier", failures=1, open_s=1.0, clock=clock)
    with pytest.raises(StageError):
        _run(breaker, StageError("verifier", "down"))
    clock.now += 1.0

    async def concurrent():
        release = asyncio.Event()

        async def probe():
            async with breaker.guard():
                await release.wait()
                raise StageError("verifier", "still down")

        task = asyncio.create_task(probe())
        await asyncio.sleep(0)
        with pytest.raises(StageUnavailable):   # a second call while the probe runs
            await _call(breaker)
        release.set()
        with pytest.raises(StageError):
            await task

    asyncio.run(concurrent())
    assert breaker.state == "open"


@pytest.mark.parametrize("error", [DeadlineExceeded("depth", "no time"), StageError("depth", "422", status=422)])
def test_deadlines_and_4xx_do_not_count(error):
    breaker = Breaker("depth", failures=1, open_s=5.0)
    with pytest.raises(StageError):
        _run(breaker, error)
    assert breaker.state == "closed"


def select_body() -> dict:
    return {"observation": observation_png(), "plans": [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2, "mode": "direct"}


def test_the_gateway_escalates_at_once_without_calling_an_open_stage(tmp_path):
    calls = {"depth": 0}

    async def broken_depth(service, request):
        if service == "depth" and request.url.path == "/v1/depth":
            calls["depth"] += 1
            return httpx.Response(500, text="Traceback: CUDA error")
        return None

    settings = Settings(record_dir=tmp_path, breaker_failures=2, breaker_open_s=60.0, readiness_cache_s=0.0)
    stages = HttpStages(settings, transports=fake_transports(FakeStages(), broken_depth))
    with TestClient(create_app(settings, stages=stages), headers=ROBOT_HEADERS) as client:
        assert client.get("/readyz").status_code == 200
        first = [client.post("/v1/select", json=select_body()).json() for _ in range(2)]
        assert [a["reason_code"] for a in first] == ["stage_failed", "stage_failed"] and calls["depth"] == 2
        answer = client.post("/v1/select", json=select_body()).json()
        assert answer["decision"] == "escalate" and answer["reason_code"] == "stage_unavailable"
        assert answer["plans"][0]["reason"] == "stage depth unavailable"
        assert calls["depth"] == 2, "an open breaker does not call the stage"
        ready = client.get("/readyz")
        assert ready.status_code == 503 and ready.json()["stages"]["depth"]["breaker"] == "open"
        assert ready.json()["stages"]["verifier"]["breaker"] == "closed"
        assert client.get("/healthz").status_code == 200
        metrics = client.get("/metrics").text
    assert 'reoi_breaker_state{stage="depth"} 2.0' in metrics and 'reoi_in_flight{service="gateway"}' in metrics


def test_readyz_is_503_while_a_stage_is_not_ready(tmp_path):
    async def depth_loading(service, request):
        if service == "depth" and request.url.path == "/readyz":
            return httpx.Response(503, json={"service": "depth", "ready": False, "error": "loading"})
        return None

    settings = Settings(record_dir=tmp_path, readiness_cache_s=0.0)
    transports = fake_transports(FakeStages(), depth_loading)
    with TestClient(create_app(settings, stages=HttpStages(settings, transports=transports)), headers=ROBOT_HEADERS) as client:
        ready = client.get("/readyz")
    assert ready.status_code == 503 and ready.json()["stages"]["depth"]["ready"] is False
