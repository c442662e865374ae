"""Behind Serve's proxy a replica's ASGI messages are pickled: the binary tensor bodies stream as memoryviews, which
do not pickle, so reoi.ray_serve.PicklableBodies sends them as bytes (the same bytes)."""

from __future__ import annotations

import asyncio
import pickle

import pytest

pytest.importorskip("ray")

from reoi.ray_serve import PicklableBodies  # noqa: E402


def test_a_view_body_goes_out_as_the_same_bytes_and_pickles():
    data = bytearray(b"\x00\x01" * 4096)

    async def app(scope, receive, send):
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": memoryview(data)[10:5000], "more_body": True})
        await send({"type": "http.response.body", "body": b"tail", "more_body": False})

    sent = []

    async def send(message):
        sent.append(pickle.loads(pickle.dumps(message)))  # what Serve's replica does with it

    with pytest.raises(TypeError, match="memoryview"):
        pickle.dumps(memoryview(data))
    asyncio.run(PicklableBodies(app)({"type": "http"}, None, send))
    assert [m.get("body") for m in sent] == [None, bytes(data[10:5000]), b"tail"]


def test_other_scopes_pass_through():
    seen = []

    async def app(scope, receive, send):
        seen.append(scope["type"])

    asyncio.run(PicklableBodies(app)({"type": "lifespan"}, None, None))
    assert seen == ["lifespan"]
