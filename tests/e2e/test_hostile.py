"""Hostile input against a real gateway process: the PNG bomb and a 70 MiB chunked body get a 4xx while
/healthz keeps answering (the timings are printed: `pytest -s`, or `python -m reoi.hostile`)."""

from __future__ import annotations

import pytest

from reoi.hostile import run, wait_alive
from reoi.stack import Stack, free_port

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def gateway(tmp_path_factory):
    out = tmp_path_factory.mktemp("hostile")
    stack = Stack(["gateway"], ports={"gateway": free_port()}, log_dir=out / "logs",
                  env={"REOI_RECORD_DIR": str(out / "decisions")})
    stack.start()
    try:
        wait_alive(stack.urls["gateway"], stack)
        yield stack
    finally:
        stack.stop()


def test_bomb_and_chunked_body_get_4xx_while_healthz_answers(gateway):
    bomb, chunked = run(gateway.urls["gateway"], gateway.robot_headers)
    for probe in (bomb, chunked):
        print(probe.line())
        assert probe.healthz_status == {200} and probe.healthz_ms, probe.line()
    assert bomb.status == 422 and "observation" in bomb.error and "pixels" in bomb.error, bomb.line()
    assert chunked.status == 413 and "limit" in chunked.error, chunked.line()
