"""What `reoi bench-latency` runs the stack on (engines) and how it loads it (concurrent clients).

An engine is a context manager `(out_dir, env) -> Engine`: the gateway's URL, the robot's headers and
the pid of every process (for their resident memory and CPU). `local` is the six processes of reoi.stack.Stack
on free loopback ports; `ray` the same services as Ray Serve deployments on a local two-node cluster
(reoi.ray_stack, the `ray` extra), its pids those of the replicas.

`run_concurrency` keeps `clients` robots posting one body each, one request after another, `calls`
times each, and reports throughput and latency of the 200 answers and the count of every status: the
gateway's admission control (settings gateway_max_in_flight, gateway_max_queue) answers 503 beyond its
limits, which are counted, not retried.
"""

from __future__ import annotations

import statistics
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Protocol


@dataclass
class Engine:
    gateway_url: str
    robot_headers: dict[str, str]
    pids: dict[str, int] = field(default_factory=dict)


@contextmanager
def local_engine(out: Path, env: dict[str, str]) -> Iterator[Engine]:
    """The six processes on free loopback ports (reoi.stack.Stack), `env` added to theirs."""
    from reoi.registry import SERVICES
    from reoi.stack import Stack, free_port

    env = {"REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": "120", **env}
    with Stack(SERVICES, ports={n: free_port() for n in SERVICES}, log_dir=out / "logs", env=env,
               ready_timeout_s=300) as stack:
        yield Engine(stack.urls["gateway"], stack.robot_headers,
                     {name: svc.process.pid for name, svc in stack.services.items() if svc.process})


def replica_pids(actors: dict[str, dict]) -> dict[str, int]:
    """Ray's actor table (ray._private.state.actors()) -> {deployment: pid} of each live Serve replica (a second
    replica of one deployment is `name#2`, and so on)."""
    from reoi.ray_stack import live_replicas

    pids: dict[str, int] = {}
    for name, live in live_replicas(actors).items():
        with_pid = [int(actor["Pid"]) for _, actor in live if actor.get("Pid")]
        pids.update({name if n == 0 else f"{name}#{n + 1}": pid for n, pid in enumerate(with_pid)})
    return pids


@contextmanager
def ray_engine(out: Path, env: dict[str, str]) -> Iterator[Engine]:
    """The services as Ray Serve deployments on a local two-node cluster (reoi.ray_stack.start_ray_stack, every
    process on 127.0.0.1), `env` added to every replica's."""
    try:
        import ray  # noqa: F401
        from ray._private import state
    except ImportError:
        raise RuntimeError("the ray engine needs the `ray` extra: pip install -e '.[ray]'") from None
    from reoi.ray_stack import start_ray_stack

    stack = start_ray_stack(nodes=2, env={"REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": "120", **env})
    try:
        yield Engine(stack.urls["gateway"], stack.robot_headers, replica_pids(state.actors()))
    finally:
        stack.stop()


ENGINES: dict[str, Callable[[Path, dict[str, str]], AbstractContextManager[Engine]]] = {
    "local": local_engine, "ray": ray_engine}


class Poster(Protocol):
    def post(self, path: str, json: dict) -> object: ...  # an httpx.Client: .status_code on the answer


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def run_concurrency(make_client: Callable[[], Poster], body: dict, clients: int, calls: int) -> dict:
    """`clients` threads, each with its own client from `make_client`, `calls` POSTs /v1/select each, started
    together -> {clients, requests, throughput_rps (200s per second of wall time), p50_ms, p95_ms (of the
    200s; None without any), statuses (count per HTTP status, "error" for a failed connection)}."""
    start_together = threading.Barrier(clients)

    def robot() -> list[tuple[str, float]]:
        client, results = make_client(), []
        start_together.wait()
        for _ in range(calls):
            began = time.perf_counter()
            try:
                status = str(client.post("/v1/select", json=body).status_code)
            except Exception:  # noqa: BLE001 - a failed connection is a result too
                status = "error"
            results.append((status, (time.perf_counter() - began) * 1e3))
        close = getattr(client, "close", None)
        if callable(close):
            close()
        return results

    began = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        results = [r for rs in pool.map(lambda _: robot(), range(clients)) for r in rs]
    wall_s = time.perf_counter() - began
    ok = [ms for status, ms in results if status == "200"]
    statuses: dict[str, int] = {}
    for status, _ in results:
        statuses[status] = statuses.get(status, 0) + 1
    return {
        "clients": clients, "requests": len(results), "throughput_rps": round(len(ok) / wall_s, 3),
        "p50_ms": round(statistics.median(ok), 1) if ok else None,
        "p95_ms": round(percentile(ok, 0.95), 1) if ok else None,
        "statuses": dict(sorted(statuses.items())),
    }


def parse_levels(text: str) -> list[int]:
    """'1,4,8' -> [1, 4, 8] (ValueError for anything but positive integers)."""
    levels = [int(part) for part in text.split(",") if part.strip()]
    if not levels or any(n < 1 for n in levels):
        raise ValueError(f"concurrency levels must be positive integers, got {text!r}")
    return levels


def parse_env(pairs: list[str]) -> dict[str, str]:
    """['REOI_GATEWAY_MAX_QUEUE=16'] -> {'REOI_GATEWAY_MAX_QUEUE': '16'} (ValueError without '=')."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--env takes KEY=VALUE, got {pair!r}")
        out[key.strip()] = value
    return out
