"""Admission control for every process: a bounded number of requests in flight and a bounded queue.

`Admission` is pure ASGI middleware. A request that finds a free slot runs; otherwise it waits in a FIFO
queue of at most `max_queue` requests (no longer than its deadline, `shared.deadlines`); beyond that it
gets 503 with `Retry-After` at once, as Triton's `max_queue_size` and Ray Serve's `max_queued_requests`
do. Overload then costs the excess a retry, never the admitted requests their answer. GET/HEAD/OPTIONS
(/healthz, /readyz, /metrics, /docs) are never queued: liveness must answer while the work queues.
"""

from __future__ import annotations

import asyncio
import collections

from prometheus_client import CollectorRegistry, Counter, Gauge
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from shared import deadlines
from shared.contracts import ErrorDetail, ErrorResponse

UNQUEUED_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
QUEUED = "reoi_queued"  # scope["state"] key: True once the request has waited for its slot (shared.service)


class AdmissionMetrics:
    def __init__(self, registry: CollectorRegistry, service: str):
        self.in_flight = Gauge("reoi_in_flight", "requests being worked on", ["service"], registry=registry).labels(service)
        self.queued = Gauge("reoi_queued", "requests waiting for a slot", ["service"], registry=registry).labels(service)
        self.rejected = Counter(
            "reoi_rejected", "requests answered 503 by admission control", ["service", "why"], registry=registry)
        self.service = service


class Admission:
    def __init__(self, app: ASGIApp, max_in_flight: int, max_queue: int, retry_after_s: int,
                 metrics: AdmissionMetrics):
        if max_in_flight < 1 or max_queue < 0:
            raise ValueError(f"need max_in_flight >= 1 and max_queue >= 0, got {max_in_flight}, {max_queue}")
        self.app, self.max_in_flight, self.max_queue, self.metrics = app, max_in_flight, max_queue, metrics
        self.retry_after_s = retry_after_s
        self.in_flight = 0
        self._waiters: collections.deque[asyncio.Future] = collections.deque()

    @property
    def queued(self) -> int:
        return len(self._waiters)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in UNQUEUED_METHODS:
            await self.app(scope, receive, send)
            return
        refusal = await self._acquire(scope)
        if refusal is not None:
            self.metrics.rejected.labels(self.metrics.service, refusal).inc()
            await self._refuse(refusal, scope)(scope, receive, send)
            return
        try:
            await self.app(scope, receive, send)
        finally:
            self._release()

    async def _acquire(self, scope: Scope) -> str | None:
        """Take a slot (waiting in the queue if need be, marked in the scope's state); -> None, or why the
        request is refused."""
        if self.in_flight < self.max_in_flight and not self._waiters:
            self._set_in_flight(self.in_flight + 1)
            return None
        if len(self._waiters) >= self.max_queue:
            return "queue full"
        scope.setdefault("state", {})[QUEUED] = True
        waiter = asyncio.get_running_loop().create_future()
        self._waiters.append(waiter)
        self.metrics.queued.set(len(self._waiters))
        left = deadlines.remaining_s()
        try:
            await asyncio.wait_for(asyncio.shield(waiter), timeout=None if left is None else max(left, 0.0))
            return None  # _release handed its slot over
        except (asyncio.TimeoutError, asyncio.CancelledError) as exc:
            if waiter.done() and not waiter.cancelled():
                self._release()  # the slot came just as we gave up: pass it on
            else:
                waiter.cancel()
                self._discard(waiter)
            if isinstance(exc, asyncio.CancelledError):
                raise
            return "deadline passed in the queue"

    def _release(self) -> None:
        while self._waiters:
            waiter = self._waiters.popleft()
            self.metrics.queued.set(len(self._waiters))
            if not waiter.done():
                waiter.set_result(None)  # the slot moves to the oldest waiter; in_flight stays
                return
        self._set_in_flight(self.in_flight - 1)

    def _discard(self, waiter: asyncio.Future) -> None:
        try:
            self._waiters.remove(waiter)
        except ValueError:
            pass
        self.metrics.queued.set(len(self._waiters))

    def _set_in_flight(self, value: int) -> None:
        self.in_flight = value
        self.metrics.in_flight.set(value)

    def _refuse(self, why: str, scope: Scope) -> JSONResponse:
        message = (f"{self.in_flight} requests in flight and {self.queued} queued (limits {self.max_in_flight} and "
                   f"{self.max_queue}); retry after {self.retry_after_s} s" if why == "queue full" else why)
        body = ErrorResponse(error="overloaded", detail=[ErrorDetail(field="request", message=message)],
                             request_id=scope.get("state", {}).get("request_id"))
        return JSONResponse(status_code=503, content=body.model_dump(),
                            headers={"Retry-After": str(self.retry_after_s)})
