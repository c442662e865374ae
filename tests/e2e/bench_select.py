"""Latency of one /v1/select (reoi mode, K=8 x T=8 demo scene): HTTP stack vs in process.

    python -m tests.e2e.bench_select [--repeats 5]

http:       six uvicorn processes (reoi.stack.Stack, free ports), timed around httpx.post.
in-process: ReoiFlow over reoi.inprocess.LocalStages (same backends, no HTTP, no JSON between stages).
One warm-up call each; prints the median and min of `--repeats` calls and the stage timings of the
median call. Not a test (no timing assertions anywhere); run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import tempfile
import time
from pathlib import Path

import httpx

from gateway.flow import ReoiFlow
from reoi.demo import make_scene
from reoi.inprocess import LocalStages
from reoi.registry import SERVICES
from reoi.stack import Stack, free_port
from shared.contracts import SelectRequest
from shared.settings import Settings


def _summary(times: list[float], timings: list[dict]) -> dict:
    order = sorted(range(len(times)), key=times.__getitem__)
    mid = order[len(order) // 2]
    return {"median_ms": round(statistics.median(times), 1), "min_ms": round(min(times), 1), "stages_ms": timings[mid]}


def bench_http(body: dict, repeats: int, out: Path) -> dict:
    times, timings = [], []
    env = {"REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": "120"}
    with Stack(SERVICES, ports={n: free_port() for n in SERVICES}, log_dir=out / "logs", env=env, ready_timeout_s=300) as stack:
        with httpx.Client(base_url=stack.urls["gateway"], timeout=300, trust_env=False) as client:
            for n in range(repeats + 1):
                start = time.perf_counter()
                answer = client.post("/v1/select", json=body).json()
                if n:
                    times.append((time.perf_counter() - start) * 1e3)
                    timings.append(answer["timings_ms"])
    return _summary(times, timings)


def bench_in_process(body: dict, repeats: int) -> dict:
    flow = ReoiFlow(LocalStages(Settings()), Settings())
    request = SelectRequest(**body)
    times, timings = [], []
    for n in range(repeats + 1):
        start = time.perf_counter()
        answer = asyncio.run(flow.select(request))
        if n:
            times.append((time.perf_counter() - start) * 1e3)
            timings.append(answer.timings_ms)
    return _summary(times, timings)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    body = make_scene().select_body(mode="reoi")
    out = Path(tempfile.mkdtemp(prefix="reoi-bench-"))
    result = {"plans": len(body["plans"]), "steps": len(body["plans"][0]),
              "in_process": bench_in_process(body, args.repeats), "http": bench_http(body, args.repeats, out)}
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
