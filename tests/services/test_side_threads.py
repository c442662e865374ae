"""shared.side_threads: a pool thread runs in its caller's context, and its CPU is counted into the caller's sink."""

import contextvars
import time
from concurrent.futures import ThreadPoolExecutor

from shared.side_threads import side_cpu, submit

TAG = contextvars.ContextVar("tag", default="none")


def _spin(seconds: float) -> str:
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass
    return TAG.get()


def test_side_thread_cpu_is_counted_and_the_context_travels():
    pool = ThreadPoolExecutor(2)
    TAG.set("request-7")
    with side_cpu() as spent:
        futures = [submit(pool, _spin, 0.05) for _ in range(3)]
        assert [f.result() for f in futures] == ["request-7"] * 3
    assert 0.14 <= spent.seconds < 1.0
    assert submit(pool, _spin, 0.01).result() == "request-7"  # outside a sink: runs, counted nowhere
    assert spent.seconds < 1.0
