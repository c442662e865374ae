"""Work a stage hands to threads of its own (a backend's pool), run in the caller's context, its CPU counted.

    future = submit(pool, fn, *args)     # fn(*args) on a pool thread, with the caller's contextvars
    with side_cpu() as spent:            # CPU seconds of the side threads started inside (reoi bench-latency)
        serving.rollout(request)
    spent.seconds

The world model's row parts and the depth network's passes run on pool threads (services.world_model.backends.
row_split, services.depth.backends.embedded); `reoi bench-latency` charges each stage its calling thread's CPU
(time.thread_time) plus what its side threads spent, so a stage split over threads still shows its whole cost.
"""

from __future__ import annotations

import contextlib
import contextvars
import threading
import time
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator


@dataclass
class SideCpu:
    seconds: float = 0.0
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def add(self, seconds: float) -> None:
        with self.lock:  # side threads of one call may finish at once
            self.seconds += seconds


_SINK: contextvars.ContextVar[SideCpu | None] = contextvars.ContextVar("reoi_side_cpu", default=None)


@contextlib.contextmanager
def side_cpu() -> Iterator[SideCpu]:
    """Counts the thread CPU of every `submit`ted call made inside (in this context) into the yielded SideCpu."""
    spent = SideCpu()
    token = _SINK.set(spent)
    try:
        yield spent
    finally:
        _SINK.reset(token)


def _timed(fn: Callable[..., Any], *args: Any) -> Any:
    start = time.thread_time()
    try:
        return fn(*args)
    finally:
        sink = _SINK.get()
        if sink is not None:
            sink.add(time.thread_time() - start)


def submit(pool: Executor, fn: Callable[..., Any], *args: Any) -> Future:
    """pool.submit(fn, *args) in a copy of the caller's context (its contextvars: request id, deadline, CPU sink)."""
    return pool.submit(contextvars.copy_context().run, _timed, fn, *args)
