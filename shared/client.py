"""Async client for calling a stage service (httpx), carrying the request id.

Any failure (connection, timeout, non-2xx, a body the contract rejects) raises `StageError`, which
the gateway turns into an escalation: a failed stage never becomes an approved plan.
"""

from __future__ import annotations

import asyncio
import functools
import time
from typing import AsyncIterator, TypeVar

import httpx
import httpcore
from pydantic import BaseModel, ValidationError

from shared import deadlines, wire
from shared.logs import REQUEST_ID_HEADER, current_request_id
from shared.tensors import TensorDecodeError
from shared.tracing import inject_trace_context

ResponseT = TypeVar("ResponseT", bound=BaseModel)


class StageError(RuntimeError):
    """A stage failed; `code` is the robot's stable reason code (shared.contracts.ReasonCode)."""

    code = "stage_failed"

    def __init__(self, stage: str, message: str, status: int | None = None):
        super().__init__(f"{stage}: {message}")
        self.stage = stage
        self.message = message
        self.status = status


class DeadlineExceeded(StageError):
    """The request's deadline (shared.deadlines) passed before or while calling the stage."""

    code = "deadline"


class AnswerTooLarge(StageError):
    """The stage's answer passed `ServiceClient.max_answer_bytes`; the rest was not read."""


SOCKET_READ_BYTES = 1 << 20
# A request whose tensors hold at most this many bytes is encoded, and an answer of at most this many bytes is
# parsed, on the event loop: cheaper than the worker-thread handoff (0.1-0.2 ms a hop, docs/performance.md).
INLINE_BYTES = 64 << 10


def read_in_large_pieces(size: int = SOCKET_READ_BYTES) -> None:
    """Make httpcore read an HTTP/1.1 answer in pieces of at least `size` bytes (its default is 64 KiB).

    Every piece costs a trip through the event loop and the h11 parser, which a stage's answer of tens of MB
    pays hundreds of times: the 58 MB answer of `reoi bench-hop` took 120-212 ms in 64 KiB reads and 93-97 ms
    in 1 MiB reads (idle machine). `READ_NUM_BYTES` is a class attribute, so this holds for every httpx client
    in the process; it only ever grows it."""
    connection = httpcore.AsyncHTTP11Connection
    connection.READ_NUM_BYTES = max(connection.READ_NUM_BYTES, size)


class ServiceClient:
    """One stage service at `base_url`. `transport` lets tests replay recorded responses; `token` (the
    internal service token) goes out as `Authorization: Bearer <token>` on every call, `/readyz` included.
    `encoding` "binary" sends tensors as a binary body (shared.wire; every TensorRoute reads one) and asks for
    one back, JSON accepted too; "json" sends and asks for JSON (for a service that reads JSON only).

    Each call is bounded by the smaller of `timeout_s` and the request's remaining deadline
    (`shared.deadlines`), which travels to the stage as the X-Request-Deadline header (ms). The answer is
    streamed and not read past `max_answer_bytes`; serialising a request whose tensors hold more than
    INLINE_BYTES, and parsing an answer of more, run in a worker thread, off the event loop."""

    max_answer_bytes: int = 128 * 2**20  # HttpStages sets settings.max_answer_mb

    def __init__(self, stage: str, base_url: str, timeout_s: float, transport: httpx.AsyncBaseTransport | None = None,
                 token: str | None = None, encoding: str = "json"):
        if encoding not in ("json", "binary"):
            raise ValueError(f"encoding must be json or binary, got {encoding!r}")
        self.stage = stage
        self.encoding = encoding
        self.base_url = base_url
        read_in_large_pieces()
        self._client = httpx.AsyncClient(
            base_url=base_url, timeout=httpx.Timeout(timeout_s), transport=transport,
            headers={"Authorization": f"Bearer {token}"} if token else None,
            limits=httpx.Limits(max_keepalive_connections=16, max_connections=64),
        )
        self.last_elapsed_ms: float = 0.0
        self.last_bytes: tuple[int, int] = (0, 0)  # (request, answer) body bytes of the last call

    async def post(self, path: str, request: BaseModel, response_model: type[ResponseT]) -> ResponseT:
        binary = self.encoding == "binary"
        headers = {"content-type": wire.MEDIA_TYPE if binary else wire.JSON_MEDIA_TYPE,
                   "accept": f"{wire.MEDIA_TYPE}, {wire.JSON_MEDIA_TYPE};q=0.5" if binary else wire.JSON_MEDIA_TYPE}
        if (rid := current_request_id()) is not None:
            headers[REQUEST_ID_HEADER] = rid
        inject_trace_context(headers)  # traceparent, when tracing is on
        timeout_s, by_deadline = self._client.timeout.read, False
        if (left := deadlines.remaining_s()) is not None:
            if left <= 0:
                raise DeadlineExceeded(self.stage, f"the deadline passed before calling {path}")
            headers[deadlines.DEADLINE_HEADER] = f"{left * 1e3:.0f}"
            by_deadline = timeout_s is None or left < timeout_s
            timeout_s = left if by_deadline else timeout_s
        inline = wire.tensor_bytes_at_most(request, INLINE_BYTES)
        if binary:  # streamed from views of the arrays: no copy of the tensors into a body
            parts = wire.encode_parts(request) if inline else await asyncio.to_thread(wire.encode_parts, request)
            headers["content-length"] = str(size := wire.body_length(parts))
            content: bytes | AsyncIterator[memoryview] = wire.stream(parts)
        else:
            dump = lambda: request.model_dump_json().encode()  # noqa: E731
            content = dump() if inline else await asyncio.to_thread(dump)  # bytes: large ones off the loop
            size = len(content)
        start = time.perf_counter()
        try:
            status, body, answer_type = await self._send(path, content, headers, timeout_s)
        except httpx.TimeoutException:
            if by_deadline:
                raise DeadlineExceeded(self.stage, f"the deadline passed while calling {path}") from None
            raise StageError(self.stage, f"timed out calling {path}") from None
        except httpx.HTTPError as exc:
            raise StageError(self.stage, f"could not reach {self.base_url}{path}: {exc!r}") from None
        finally:
            self.last_elapsed_ms = (time.perf_counter() - start) * 1e3
        if status >= 400:
            text = body[:300].decode("utf-8", "replace")
            raise StageError(self.stage, f"{path} answered {status}: {text}", status)
        self.last_bytes = (size, len(body))
        parse = functools.partial(wire.parse, model=response_model) if wire.is_binary(answer_type) else \
            response_model.model_validate_json
        try:
            return parse(body) if len(body) <= INLINE_BYTES else await asyncio.to_thread(parse, body)
        except ValidationError as exc:
            raise StageError(self.stage, f"{path} answered a body the contract rejects: {exc.errors()[:3]}") from None
        except TensorDecodeError as exc:
            raise StageError(self.stage, f"{path} answered a malformed binary body: {exc}") from None

    async def _send(self, path: str, content: bytes | AsyncIterator[memoryview], headers: dict,
                    timeout_s: float | None) -> tuple[int, bytes, str | None]:
        """POST and read the answer, at most `max_answer_bytes` of it (else AnswerTooLarge)."""
        timeout = httpx.Timeout(timeout_s)
        try:
            async with asyncio.timeout(timeout_s):  # the whole exchange, not only each read
                async with self._client.stream("POST", path, content=content, headers=headers, timeout=timeout) as response:
                    declared = response.headers.get("content-length")
                    if declared is not None and declared.isdigit() and int(declared) > self.max_answer_bytes:
                        raise self._too_large(path, f"declares {declared} bytes")
                    chunks, size = [], 0
                    async for chunk in response.aiter_bytes():
                        size += len(chunk)
                        if size > self.max_answer_bytes:
                            raise self._too_large(path, f"passed {size} bytes")
                        chunks.append(chunk)
                    return response.status_code, b"".join(chunks), response.headers.get("content-type")
        except TimeoutError:
            raise httpx.ReadTimeout(f"{path} took longer than {timeout_s} s") from None

    def _too_large(self, path: str, what: str) -> AnswerTooLarge:
        return AnswerTooLarge(self.stage, f"{path} answer {what}, over the limit of {self.max_answer_bytes}")

    async def get_json(self, path: str) -> dict:
        response = await self._client.get(path)
        return {"status": response.status_code, "body": response.json()}

    async def aclose(self) -> None:
        await self._client.aclose()
