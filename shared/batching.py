"""Dynamic batching across requests, as LitServe and Triton do: calls that arrive close together run as one batch.

    batcher = Batcher(run_batch, max_size=64, max_wait_ms=2, size=lambda item: len(item.plans), key=...)
    result = batcher.submit(item)      # from a route's worker thread: blocks until its batch has run

One worker thread per batcher takes the oldest waiting item, waits at most `max_wait_ms` for more items of the same
`key` (items that can share one batch: e.g. the same number of steps) until their `size`s sum to `max_size`, and calls
`run(items) -> results` (one result per item, in order). While a batch runs, new items queue, and the next batch takes
them all (so under load batches fill without any wait). An item larger than `max_size` runs alone, and so does
an item whose key is an `Alone` (`key` says it may share a batch with nobody): it never waits for company. An item
whose deadline (`shared.deadlines`, read where it was submitted) has passed before its batch starts is dropped from the
batch: its `submit` raises `deadlines.DeadlinePassed` (a stage answers 503). If `run` raises, every item of that batch
gets the exception. The worker exits after `idle_s` without work and restarts on the next submit.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Callable, Generic, Hashable, TypeVar

from shared import deadlines

# Batch sizes from which the embedded backends' rows come out bit for bit the same in any batch (tested in
# tests/world_model/test_batched_rollout.py and tests/services/test_stage_batching.py): world-model plans, depth
# images. Smaller batches differ in the last float bits. The services merge requests only at or above them, and
# the gateway's pipelined chunks (gateway.pipeline) are never smaller.
ROW_STABLE_PLANS = 8
ROW_STABLE_IMAGES = 16


def even_parts(total: int, count: int) -> list[tuple[int, int]]:
    """[lo, hi) ranges cutting `total` rows into `count` contiguous parts as even as they go (the first ones one
    larger): even_parts(9, 2) == [(0, 5), (5, 9)]."""
    base, extra = divmod(total, count)
    bounds, lo = [], 0
    for n in range(count):
        hi = lo + base + (n < extra)
        bounds.append((lo, hi))
        lo = hi
    return bounds


GPU_MAX_WAIT_MS = 2.0  # the batchers' default wait for company on a CUDA device (on the CPU: none)


def default_max_wait_ms(configured: float | None, device: str) -> float:
    """A service batcher's wait for company: `configured` if set, else GPU_MAX_WAIT_MS on a CUDA device and 0 on
    the CPU. On the CPU a merged batch costs the same CPU per row (the linear layers are already large GEMMs at 8
    plans), so waiting buys a lone robot nothing but latency; requests that queue while a batch runs still merge."""
    if configured is not None:
        return configured
    return GPU_MAX_WAIT_MS if device.startswith("cuda") else 0.0


@dataclass(frozen=True)
class Alone:
    """A batch key that no other item shares (`key` returns `Alone(id(item))` for an item that must run by
    itself): the batcher runs it as soon as the worker takes it, without waiting `max_wait_ms` for company."""

    token: Hashable


Item = TypeVar("Item")
Result = TypeVar("Result")


@dataclass
class _Entry:
    item: Any
    key: Hashable
    size: int
    deadline: float | None                       # time.monotonic() instant, None: no deadline
    arrived: float = field(default_factory=time.monotonic)
    future: Future = field(default_factory=Future)


class Batcher(Generic[Item, Result]):
    def __init__(
        self, run: Callable[[list[Item]], list[Result]], max_size: int, max_wait_ms: float,
        size: Callable[[Item], int] = lambda item: 1, key: Callable[[Item], Hashable] = lambda item: None,
        name: str = "batcher", idle_s: float = 5.0,
    ):
        if max_size < 1:
            raise ValueError(f"max_size must be >= 1, got {max_size}")
        if max_wait_ms < 0:
            raise ValueError(f"max_wait_ms must be >= 0, got {max_wait_ms}")
        self.run, self.max_size, self.max_wait_s = run, max_size, max_wait_ms / 1e3
        self.size, self.key, self.name, self.idle_s = size, key, name, idle_s
        self._pending: deque[_Entry] = deque()
        self._cond = threading.Condition()
        self._worker: threading.Thread | None = None
        self.batches = 0                         # batches run so far (for metrics and tests)
        self.last_batch_sizes: list[int] = []    # the item sizes of the latest batch

    @property
    def queued(self) -> int:
        """Items waiting for a batch now (not those of the batch that runs)."""
        with self._cond:
            return len(self._pending)

    def submit(self, item: Item) -> Result:
        """Queue `item`, block until its batch has run -> its result (or the batch's exception)."""
        left = deadlines.remaining_s()
        entry = _Entry(item, self.key(item), self.size(item), None if left is None else time.monotonic() + left)
        with self._cond:
            self._pending.append(entry)
            if self._worker is None:
                self._worker = threading.Thread(target=self._work, name=f"{self.name}-batcher", daemon=True)
                self._worker.start()
            self._cond.notify_all()
        return entry.future.result()

    # ---- the worker -------------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            batch = self._next_batch()
            if batch is None:
                return
            self._run(batch)

    def _next_batch(self) -> list[_Entry] | None:
        with self._cond:
            while not self._pending:
                if not self._cond.wait(self.idle_s) and not self._pending:
                    self._worker = None
                    return None
            first = self._pending[0]
            close_at = first.arrived + (0.0 if isinstance(first.key, Alone) else self.max_wait_s)
            while self._fill(first.key) < self.max_size and (left := close_at - time.monotonic()) > 0:
                self._cond.wait(left)
            return self._take(first.key)

    def _fill(self, key: Hashable) -> int:
        return sum(e.size for e in self._pending if e.key == key)

    def _take(self, key: Hashable) -> list[_Entry]:
        """The oldest item and the next items of its key while they fit (in arrival order); the rest stay queued."""
        batch, total, kept, now = [], 0, deque(), time.monotonic()
        for entry in self._pending:
            if entry.key != key or (batch and total + entry.size > self.max_size):
                kept.append(entry)
            elif entry.deadline is not None and entry.deadline <= now:
                entry.future.set_exception(deadlines.DeadlinePassed(
                    f"the deadline passed {(now - entry.deadline) * 1e3:.0f} ms before its batch started"))
            else:
                batch.append(entry)
                total += entry.size
        self._pending = kept
        return batch

    def _run(self, batch: list[_Entry]) -> None:
        if not batch:
            return
        self.batches += 1
        self.last_batch_sizes = [e.size for e in batch]
        try:
            results = self.run([e.item for e in batch])
            if len(results) != len(batch):
                raise RuntimeError(f"{self.name}: a batch of {len(batch)} gave {len(results)} results")
        except BaseException as exc:  # noqa: BLE001 - handed to every caller of the batch
            for entry in batch:
                entry.future.set_exception(exc)
            return
        for entry, result in zip(batch, results):
            entry.future.set_result(result)
