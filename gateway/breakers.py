"""A circuit breaker per stage: a stage that keeps failing is not waited on.

closed    -> every call goes through; `failures` consecutive failures (errors, timeouts, garbage) open it.
open      -> calls escalate at once with StageUnavailable ("stage X unavailable") for `open_s` seconds.
half_open -> after that, one probe call goes through (the others still escalate at once); its success
             closes the breaker, its failure opens it again for `open_s`.

A call cut short by the request's own deadline (DeadlineExceeded) or answered 4xx (about the request)
says nothing about the stage and is not counted: a robot that sends tiny deadlines or odd input must not
open the breakers for everyone else.
"""

from __future__ import annotations

import time
from contextlib import asynccontextmanager
from typing import AsyncIterator, Callable, Literal

from prometheus_client.core import GaugeMetricFamily
from prometheus_client.registry import Collector

from shared.client import DeadlineExceeded, StageError
from shared.contracts import StageHealth

State = Literal["closed", "open", "half_open"]
STATE_VALUE = {"closed": 0, "half_open": 1, "open": 2}


class StageUnavailable(StageError):
    """The stage's breaker is open: the request escalates without calling it."""

    code = "stage_unavailable"


class Breaker:
    def __init__(self, stage: str, failures: int, open_s: float, clock: Callable[[], float] = time.monotonic):
        if failures < 1 or open_s <= 0:
            raise ValueError(f"need failures >= 1 and open_s > 0, got {failures}, {open_s}")
        self.stage, self.failures, self.open_s, self.clock = stage, failures, open_s, clock
        self.consecutive_failures = 0
        self.rejected = 0
        self._opened_at: float | None = None
        self._probing = False

    @property
    def state(self) -> State:
        if self._opened_at is None:
            return "closed"
        return "half_open" if self.clock() - self._opened_at >= self.open_s else "open"

    def refuse_if_open(self) -> None:
        """Raise StageUnavailable while open (not half-open: that waits for its probe in `guard`)."""
        if self.state == "open":
            raise self._refusal("open")

    def _refusal(self, state: State) -> StageUnavailable:
        self.rejected += 1
        return StageUnavailable(self.stage, f"circuit breaker {state} after {self.consecutive_failures} consecutive failures")

    @asynccontextmanager
    async def guard(self) -> AsyncIterator[None]:
        """Wrap one call to the stage: refuses it while open, counts how it ended."""
        state = self.state
        if state == "open" or (state == "half_open" and self._probing):
            raise self._refusal(state)
        probe = state == "half_open"
        self._probing = self._probing or probe
        try:
            yield
        except DeadlineExceeded:
            raise
        except StageError as exc:
            if exc.status is None or not 400 <= exc.status < 500:  # a 4xx judges the request, not the stage
                self._failed()
            raise
        else:
            self.consecutive_failures, self._opened_at = 0, None
        finally:
            if probe:
                self._probing = False

    def _failed(self) -> None:
        self.consecutive_failures += 1
        if self.consecutive_failures >= self.failures or self._opened_at is not None:
            self._opened_at = self.clock()  # (re)open: also a failed half-open probe

    def health(self, ready: bool, error: str | None = None) -> StageHealth:
        return StageHealth(ready=ready, breaker=self.state, consecutive_failures=self.consecutive_failures,
                           rejected=self.rejected, error=error)


class BreakerCollector(Collector):
    """Prometheus gauge `reoi_breaker_state{stage}` (0 closed, 1 half-open, 2 open) of the breakers that
    `breakers()` returns at scrape time (the gateway's backend loads after the app is built)."""

    def __init__(self, breakers: Callable[[], dict[str, Breaker]]):
        self.breakers = breakers

    def collect(self):
        gauge = GaugeMetricFamily("reoi_breaker_state", "circuit breaker per stage: 0 closed, 1 half-open, 2 open",
                                  labels=["stage"])
        failures = GaugeMetricFamily("reoi_breaker_consecutive_failures", "consecutive failures per stage",
                                     labels=["stage"])
        for stage, breaker in self.breakers().items():
            gauge.add_metric([stage], STATE_VALUE[breaker.state])
            failures.add_metric([stage], breaker.consecutive_failures)
        yield gauge
        yield failures
