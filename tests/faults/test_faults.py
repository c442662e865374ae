"""The fault suite over real processes: a gateway and five fake stage processes (tests.faults.fake_stage).
A stage that is paused (SIGSTOP), killed (kill -9), slow, answering garbage or implausible depth never
yields execute; once its breaker opens, escalations come at once without calling it (the latencies are
printed, not asserted: `pytest -s`)."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import httpx
import pytest

from reoi.registry import ServiceSpec
from reoi.stack import ServiceProcess, Stack, free_port
from tests.gateway.fakes import observation_png

pytestmark = pytest.mark.e2e

STAGES = ("world_model", "segmentation", "inpainting", "depth", "verifier")
FAKE_FACTORY = "tests.faults.fake_stage:create_app"
STAGE_TIMEOUT_S, BREAKER_FAILURES, BREAKER_OPEN_S = 1.5, 2, 3.0


def select_body(**fields) -> dict:
    """Every request of the suite is built here (auth headers, when added, go in `select`)."""
    return {"observation": observation_png(), "plans": [[[0.0, 0.0, 0.3, 0.0]] * 6] * 3, **fields}


def select(stack, **fields) -> tuple[dict, float]:
    """POST /v1/select -> (the answer, seconds it took)."""
    start = time.perf_counter()
    response = stack.client.post(stack.urls["gateway"] + "/v1/select", json=select_body(**fields),
                                 headers=stack.robot_headers)
    assert response.status_code == 200, response.text
    return response.json(), time.perf_counter() - start


def fake(stack, stage: str, path: str, body: dict | None = None) -> dict:
    url = stack.urls[stage] + path
    with httpx.Client(timeout=10, trust_env=False, headers=stack.service_headers) as client:
        return (client.post(url, json=body) if body is not None else client.get(url)).json()


def wait_for(condition, timeout_s: float = 30.0, what: str = "condition") -> None:
    pause = threading.Event()
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} not reached in {timeout_s} s"
        pause.wait(0.05)


def gateway_ready(stack) -> bool:
    try:
        return httpx.get(stack.urls["gateway"] + "/readyz", timeout=5, trust_env=False).status_code == 200
    except httpx.HTTPError:
        return False


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults")
    running = Stack(["gateway"], ports={"gateway": free_port()}, log_dir=out / "logs", env={
        "REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": str(STAGE_TIMEOUT_S),
        "REOI_BREAKER_FAILURES": str(BREAKER_FAILURES), "REOI_BREAKER_OPEN_S": str(BREAKER_OPEN_S),
        "REOI_READINESS_CACHE_S": "0.2",
    }, ready_timeout_s=120)
    for stage in STAGES:
        spec = ServiceSpec(stage, FAKE_FACTORY, 0, f"REOI_{stage.upper()}_URL", "fake stage")
        running.services[stage] = ServiceProcess(spec=spec, host="127.0.0.1", port=free_port(),
                                                 log_path=Path(out / "logs") / f"fake_{stage}.log")
    with running, httpx.Client(timeout=60, trust_env=False) as client:  # one keep-alive client, as a robot's
        running.client = client
        yield running


@pytest.fixture(autouse=True)
def healthy(stack):
    """Before each test: every live fake resumed and answering normally, the gateway ready, and one request
    that executes (which also closes a half-open breaker left by the test before)."""
    for stage in STAGES:
        process = stack.services[stage].process
        if process.poll() is None:
            os.kill(process.pid, signal.SIGCONT)
            fake(stack, stage, "/fake/mode", {"mode": "ok"})
    wait_for(lambda: gateway_ready(stack), what="gateway /readyz 200")
    answer, _ = select(stack)
    assert answer["decision"] == "execute" and answer["reason_code"] == "verified", answer


def _timings(answers: list[tuple[dict, float]]) -> str:
    """'code client-ms (gateway-ms)' per answer: the robot's wait, and the gateway's own timings_ms.total."""
    return ", ".join(f"{a['reason_code']} {t * 1e3:.1f} ms ({a['timings_ms']['total']:.1f})" for a, t in answers)


def _never_execute(answers: list[dict]) -> None:
    assert all(a["decision"] == "escalate" and a["selected"] is None for a in answers), answers


def test_garbage_answers_escalate(stack):
    fake(stack, "segmentation", "/fake/mode", {"mode": "garbage"})
    answer, _ = select(stack)
    _never_execute([answer])
    assert answer["reason_code"] == "stage_failed" and answer["plans"][0]["reason"] == "stage segmentation failed"


@pytest.mark.parametrize("depth_m", [-5.0, 1e30])
def test_implausible_depth_escalates_naming_depth(stack, depth_m):
    fake(stack, "depth", "/fake/mode", {"mode": "depth", "depth_m": depth_m})
    answer, _ = select(stack)
    _never_execute([answer])
    assert answer["reason_code"] == "implausible" and answer["plans"][0]["reason"] == "stage depth answered implausibly"


def test_a_slow_stage_hits_the_deadline_then_opens_its_breaker(stack):
    fake(stack, "depth", "/fake/mode", {"mode": "slow", "delay_s": 30})
    short, took = select(stack, deadline_ms=400)
    print(f"\nslow depth, deadline_ms=400: escalated ({short['reason_code']}) after {took * 1e3:.0f} ms")
    assert short["reason_code"] == "deadline"
    timed_out = [select(stack)[0] for _ in range(BREAKER_FAILURES)]   # each waits out the stage timeout
    assert [a["reason_code"] for a in timed_out] == ["stage_failed"] * BREAKER_FAILURES
    before = fake(stack, "depth", "/fake/calls")
    fast = [select(stack) for _ in range(5)]
    _never_execute([short, *timed_out, *(a for a, _ in fast)])
    assert {a["reason_code"] for a, _ in fast} == {"stage_unavailable"}
    assert fast[0][0]["plans"][0]["reason"] == "stage depth unavailable"
    assert fake(stack, "depth", "/fake/calls") == before, "an open breaker does not call the stage"
    print(f"breaker open: escalations in {_timings(fast)} "
          f"(stage timeout {STAGE_TIMEOUT_S * 1e3:.0f} ms)")
    assert not gateway_ready(stack)


def test_a_paused_verifier_never_executes(stack):
    process = stack.services["verifier"].process
    os.kill(process.pid, signal.SIGSTOP)
    try:
        answers = [select(stack) for _ in range(BREAKER_FAILURES + 3)]
        _never_execute([a for a, _ in answers])
        codes = [a["reason_code"] for a, _ in answers]
        assert codes[:BREAKER_FAILURES] == ["stage_failed"] * BREAKER_FAILURES
        assert set(codes[BREAKER_FAILURES:]) == {"stage_unavailable"}
        assert answers[-1][0]["plans"][0]["reason"] == "stage verifier unavailable"
        print(f"\npaused verifier: {_timings(answers)}")
        ready = httpx.get(stack.urls["gateway"] + "/readyz", timeout=10, trust_env=False)
        assert ready.status_code == 503 and ready.json()["stages"]["verifier"]["breaker"] in ("open", "half_open")
        assert httpx.get(stack.urls["gateway"] + "/healthz", timeout=5, trust_env=False).status_code == 200
    finally:
        os.kill(process.pid, signal.SIGCONT)


def test_a_killed_stage_never_executes_and_the_gateway_is_not_ready(stack):
    """Last in the module: the killed fake stays dead."""
    process = stack.services["depth"].process
    process.kill()
    process.wait(timeout=10)
    answers = [select(stack) for _ in range(BREAKER_FAILURES + 2)]
    _never_execute([a for a, _ in answers])
    codes = [a["reason_code"] for a, _ in answers]
    assert codes[:BREAKER_FAILURES] == ["stage_failed"] * BREAKER_FAILURES and codes[-1] == "stage_unavailable"
    print(f"\nkilled depth: {_timings(answers)}")
    def readyz() -> dict:
        return httpx.get(stack.urls["gateway"] + "/readyz", timeout=10, trust_env=False).json()

    assert readyz()["ready"] is False                     # the open breaker alone makes the gateway not ready
    # the stage's own /readyz is asked at most every readiness_cache_s: once asked, it names the dead stage
    wait_for(lambda: readyz()["stages"]["depth"]["ready"] is False, 10, "the gateway to see depth's /readyz fail")
    ready = readyz()
    assert ready["ready"] is False and ready["stages"]["depth"]["error"]
