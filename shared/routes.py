"""`TensorRoute`: the route class of every service router, so that each route takes and answers either
encoding (JSON, or the binary tensor bodies of shared.wire) with no code of its own.

The request's Content-Type picks how its body is read; its Accept picks the answer's encoding (binary
only when Accept lists application/vnd.reoi.tensors). A binary body is decoded before FastAPI sees it:
FastAPI then validates the decoded message with the route's own pydantic model, exactly as it does a
JSON body, so the contracts in shared.contracts stay the one description of each message.
"""

from __future__ import annotations

import functools
import inspect
from contextvars import ContextVar
from typing import Any, Callable

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from fastapi.routing import APIRoute
from pydantic import BaseModel
from starlette.datastructures import Headers
from starlette.types import Receive, Scope, Send

from shared import wire

_ANSWER_BINARY: ContextVar[bool] = ContextVar("reoi_answer_binary", default=False)


class _BinaryBodyRequest(Request):
    """A request whose binary tensor body (shared.wire) is already decoded. FastAPI reads a body through
    `json()` only when the content type says JSON, so this request says so; `json()` gives the message."""

    def __init__(self, scope: Scope, receive: Receive, body: bytes, message: dict):
        super().__init__(scope, receive)
        self._body, self._message = body, message

    @property
    def headers(self) -> Headers:
        raw = [(k, v) for k, v in self.scope["headers"] if k != b"content-type"]
        return Headers(raw=raw + [(b"content-type", wire.JSON_MEDIA_TYPE.encode())])

    async def body(self) -> bytes:
        return self._body

    async def json(self) -> Any:
        return self._message


class PartsResponse(Response):
    """A binary body sent as its parts (`wire.chunks`: views of the arrays, never joined into one body).

    Not Starlette's StreamingResponse: under uvicorn's ASGI spec 2.3 that one runs every answer in a task group
    with a second task listening for the client's disconnect, for a body that is already made (part of the small
    hop's cost removed in docs/performance.md, session 15). A client that has gone makes the server's send fail or
    drop the rest, as for any answer."""

    media_type = wire.MEDIA_TYPE

    def __init__(self, parts: list[bytes | memoryview], status_code: int = 200):
        self.parts = parts
        super().__init__(content=None, status_code=status_code)
        self.headers["content-length"] = str(wire.body_length(parts))

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        await send({"type": "http.response.start", "status": self.status_code, "headers": self.raw_headers})
        for chunk in wire.chunks(self.parts):
            await send({"type": "http.response.body", "body": chunk, "more_body": True})
        await send({"type": "http.response.body", "body": b"", "more_body": False})


def _answer_negotiated(endpoint: Callable) -> Callable:
    """`endpoint`, answering its model as a binary body when the request's Accept asked for one."""
    def binary(result: Any) -> Any:
        if _ANSWER_BINARY.get() and isinstance(result, BaseModel):
            return PartsResponse(wire.encode_parts(result))  # sent from views of the arrays
        return result

    if inspect.iscoroutinefunction(endpoint):
        @functools.wraps(endpoint)
        async def answer_async(*args: Any, **kwargs: Any) -> Any:
            result = await endpoint(*args, **kwargs)
            return await run_in_threadpool(binary, result) if _ANSWER_BINARY.get() else result
        return answer_async

    @functools.wraps(endpoint)
    def answer(*args: Any, **kwargs: Any) -> Any:
        return binary(endpoint(*args, **kwargs))
    return answer


class TensorRoute(APIRoute):
    """The route class of every service router (`APIRouter(route_class=TensorRoute)`): the body may be JSON or
    binary (Content-Type: application/vnd.reoi.tensors, shared.wire), and the answer is binary when Accept
    lists that type, else JSON. Both are validated by the route's pydantic models, so every limit on a
    Tensor (shape checks, byte counts, N and K x T caps) holds for either; a malformed binary body is a 422
    naming the field (TensorDecodeError)."""

    def __init__(self, path: str, endpoint: Callable, **kwargs: Any):
        super().__init__(path, _answer_negotiated(endpoint), **kwargs)

    def get_route_handler(self) -> Callable:
        handler = super().get_route_handler()

        async def negotiated(request: Request) -> Response:
            token = _ANSWER_BINARY.set(wire.accepts_binary(request.headers.get("accept")))
            try:
                if wire.is_binary(request.headers.get("content-type")):  # decoded here: a bad body is a 422
                    body = await request.body()
                    request = _BinaryBodyRequest(request.scope, request.receive, body, wire.decode(body))
                return await handler(request)
            finally:
                _ANSWER_BINARY.reset(token)
        return negotiated
