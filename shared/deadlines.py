"""Request deadlines: how much time a request has left, carried from hop to hop.

A request's budget comes from the body's `deadline_ms`, else the `X-Request-Deadline` header (milliseconds
left, as the gateway sends it to every stage), else `settings.default_deadline_ms`. It is held as an
absolute `time.monotonic()` instant in a context variable, so the code of one request (the route, the
stage client, a worker thread started with `asyncio.to_thread`) reads the same deadline. Relative
milliseconds on the wire keep the hops independent of clock skew between machines.
"""

from __future__ import annotations

import math
import time
from contextvars import ContextVar, Token

DEADLINE_HEADER = "X-Request-Deadline"

_arrival: ContextVar[float | None] = ContextVar("reoi_arrival", default=None)
_deadline: ContextVar[float | None] = ContextVar("reoi_deadline", default=None)


class DeadlinePassed(RuntimeError):
    """The request's deadline passed before the work started."""


def parse_budget_ms(value: str | None) -> float | None:
    """The header's remaining milliseconds, or None if absent or not a positive finite number."""
    if value is None:
        return None
    try:
        budget = float(value)
    except ValueError:
        return None
    return budget if math.isfinite(budget) and budget >= 0 else None


def start(budget_ms: float, now: float | None = None) -> tuple[Token, Token]:
    """Begin a request with `budget_ms` from `now` (default: this instant); -> tokens for `reset`."""
    now = time.monotonic() if now is None else now
    return _arrival.set(now), _deadline.set(now + budget_ms / 1e3)


def reset(tokens: tuple[Token, Token]) -> None:
    _arrival.reset(tokens[0])
    _deadline.reset(tokens[1])


def tighten(budget_ms: float | None) -> None:
    """A budget from the body, counted from the request's arrival: the deadline only ever moves earlier."""
    if budget_ms is None:
        return
    arrival = _arrival.get()
    if arrival is None:
        arrival = time.monotonic()
        _arrival.set(arrival)
    candidate = arrival + budget_ms / 1e3
    current = _deadline.get()
    _deadline.set(candidate if current is None else min(current, candidate))


def remaining_s() -> float | None:
    """Seconds left before the deadline (negative once passed), or None outside a request."""
    deadline = _deadline.get()
    return None if deadline is None else deadline - time.monotonic()


def check(what: str = "the work") -> None:
    """Raise DeadlinePassed if the deadline has passed."""
    left = remaining_s()
    if left is not None and left <= 0:
        raise DeadlinePassed(f"the deadline passed {-left * 1e3:.0f} ms before {what} started")
