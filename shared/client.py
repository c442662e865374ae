"""Async client for calling a stage service (httpx), carrying the request id.

Any failure (connection, timeout, non-2xx, a body the contract rejects) raises `StageError`, which
the gateway turns into an escalation: a failed stage never becomes an approved plan.
"""

from __future__ import annotations

import time
from typing import TypeVar

import httpx
from pydantic import BaseModel, ValidationError

from shared.logs import REQUEST_ID_HEADER, current_request_id
from shared.tracing import inject_trace_context

ResponseT = TypeVar("ResponseT", bound=BaseModel)


class StageError(RuntimeError):
    def __init__(self, stage: str, message: str, status: int | None = None):
        super().__init__(f"{stage}: {message}")
        self.stage = stage
        self.message = message
        self.status = status


class ServiceClient:
    """One stage service at `base_url`. `transport` lets tests replay recorded responses."""

    def __init__(self, stage: str, base_url: str, timeout_s: float, transport: httpx.AsyncBaseTransport | None = None):
        self.stage = stage
        self.base_url = base_url
        self._client = httpx.AsyncClient(
            base_url=base_url, timeout=httpx.Timeout(timeout_s), transport=transport,
            limits=httpx.Limits(max_keepalive_connections=16, max_connections=64),
        )
        self.last_elapsed_ms: float = 0.0

    async def post(self, path: str, request: BaseModel, response_model: type[ResponseT]) -> ResponseT:
        headers = {"content-type": "application/json"}
        if (rid := current_request_id()) is not None:
            headers[REQUEST_ID_HEADER] = rid
        inject_trace_context(headers)  # traceparent, when tracing is on
        start = time.perf_counter()
        try:
            response = await self._client.post(path, content=request.model_dump_json(), headers=headers)
        except httpx.TimeoutException:
            raise StageError(self.stage, f"timed out calling {path}") from None
        except httpx.HTTPError as exc:
            raise StageError(self.stage, f"could not reach {self.base_url}{path}: {exc!r}") from None
        finally:
            self.last_elapsed_ms = (time.perf_counter() - start) * 1e3
        if response.status_code >= 400:
            raise StageError(self.stage, f"{path} answered {response.status_code}: {response.text[:300]}", response.status_code)
        try:
            return response_model.model_validate_json(response.content)
        except ValidationError as exc:
            raise StageError(self.stage, f"{path} answered a body the contract rejects: {exc.errors()[:3]}") from None

    async def get_json(self, path: str) -> dict:
        response = await self._client.get(path)
        return {"status": response.status_code, "body": response.json()}

    async def aclose(self) -> None:
        await self._client.aclose()
