"""Request deadlines (shared.deadlines) and how the stage client honours them (shared.client)."""

from __future__ import annotations

import asyncio

import httpx
import pytest

from shared import deadlines
from shared.client import DeadlineExceeded, ServiceClient
from shared.contracts import ErrorDetail


@pytest.mark.parametrize("value, expected", [("250", 250.0), ("0", 0.0), (None, None), ("soon", None), ("-3", None),
                                             ("nan", None), ("inf", None)])
def test_header_budget_parsing(value, expected):
    assert deadlines.parse_budget_ms(value) == expected


def test_a_body_budget_only_moves_the_deadline_earlier():
    tokens = deadlines.start(1000.0, now=50.0)
    try:
        deadlines.tighten(5000.0)
        assert deadlines._deadline.get() == pytest.approx(51.0)
        deadlines.tighten(200.0)
        assert deadlines._deadline.get() == pytest.approx(50.2)
    finally:
        deadlines.reset(tokens)
    assert deadlines.remaining_s() is None


def test_the_client_sends_the_remaining_budget_and_refuses_a_passed_deadline():
    seen = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers["x-request-deadline"])
        return httpx.Response(200, json={"field": "f", "message": "m"})

    async def scenario():
        client = ServiceClient("depth", "http://stage", 20.0, httpx.MockTransport(handler))
        tokens = deadlines.start(5000.0)
        try:
            assert await client.post("/v1/x", ErrorDetail(field="a", message="b"), ErrorDetail)
        finally:
            deadlines.reset(tokens)
        tokens = deadlines.start(0.0)
        try:
            with pytest.raises(DeadlineExceeded):
                await client.post("/v1/x", ErrorDetail(field="a", message="b"), ErrorDetail)
        finally:
            deadlines.reset(tokens)
        await client.aclose()

    asyncio.run(scenario())
    assert len(seen) == 1 and 4000 < float(seen[0]) <= 5000
