"""`reoi bench-latency`: how fast one `/v1/select` answers and how much memory the stack holds.

    reoi bench-latency [--repeats 20] [--plans 8] [--steps 8] [--mode reoi] [--json out/latency.json]

http:       the six processes (reoi.stack.Stack on free loopback ports), timed around the robot's POST.
in-process: ReoiFlow over reoi.inprocess.LocalStages: the same backends called directly, no HTTP and
            no JSON between stages (what "calling the same stages in one process" costs).
Prints p50 / p90 / min for both, the HTTP overhead, the median call's stage timings, and the resident
memory (VmRSS) of every process of the stack after the runs. One warm-up call each is not counted.
Figures, not assertions: run it on an otherwise idle machine; the design targets are p50 <= 750 ms
for 8 plans x 8 steps, HTTP overhead <= 10 %, and the whole stack under 4 GiB resident.
"""

from __future__ import annotations

import asyncio
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Optional

import typer

TARGET_P50_MS = 750.0
TARGET_OVERHEAD = 0.10
TARGET_RSS_GIB = 4.0


def rss_bytes(pid: int) -> int:
    """Resident set size of a process (Linux /proc), 0 if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return 0


def summarize(times_ms: list[float], timings: list[dict]) -> dict:
    ordered = sorted(times_ms)
    mid = min(range(len(times_ms)), key=lambda i: abs(times_ms[i] - statistics.median(times_ms)))
    return {
        "p50_ms": round(statistics.median(times_ms), 1),
        "p90_ms": round(ordered[min(len(ordered) - 1, int(0.9 * len(ordered)))], 1),
        "min_ms": round(ordered[0], 1),
        "stages_ms": timings[mid],
    }


def bench_http(body: dict, repeats: int, out: Path) -> tuple[dict, dict[str, int]]:
    import httpx

    from reoi.registry import SERVICES
    from reoi.stack import Stack, free_port

    env = {"REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": "120"}
    times, timings = [], []
    with Stack(SERVICES, ports={n: free_port() for n in SERVICES}, log_dir=out / "logs", env=env,
               ready_timeout_s=300) as stack:
        with httpx.Client(base_url=stack.urls["gateway"], timeout=300, trust_env=False,
                          headers=stack.robot_headers) as client:
            for n in range(repeats + 1):
                start = time.perf_counter()
                response = client.post("/v1/select", json=body)
                elapsed = (time.perf_counter() - start) * 1e3
                response.raise_for_status()
                if n:
                    times.append(elapsed)
                    timings.append(response.json()["timings_ms"])
        memory = {name: rss_bytes(svc.process.pid) for name, svc in stack.services.items() if svc.process}
    return summarize(times, timings), memory


def bench_in_process(body: dict, repeats: int) -> dict:
    from gateway.flow import ReoiFlow
    from reoi.inprocess import LocalStages
    from shared.contracts import SelectRequest
    from shared.settings import Settings

    settings = Settings()
    flow = ReoiFlow(LocalStages(settings), settings)
    request = SelectRequest(**body)
    times, timings = [], []
    for n in range(repeats + 1):
        start = time.perf_counter()
        answer = asyncio.run(flow.select(request))
        if n:
            times.append((time.perf_counter() - start) * 1e3)
            timings.append(answer.timings_ms)
    return summarize(times, timings)


def bench_latency(
    repeats: int = typer.Option(20, help="timed calls per path (after one warm-up)"),
    plans: int = typer.Option(8, help="K candidate plans"),
    steps: int = typer.Option(8, help="T steps per plan"),
    mode: str = typer.Option("reoi", help="reoi | direct | trust_region"),
    seed: int = typer.Option(None, help="demo scene seed (default: the demo's)"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="also write the figures here"),
) -> None:
    """Latency of /v1/select over HTTP vs in process, and the stack's resident memory."""
    from rich.console import Console
    from rich.table import Table

    from reoi.demo import DEMO_SEED, make_scene

    body = make_scene(seed=DEMO_SEED if seed is None else seed, plans=plans, steps=steps).select_body(mode=mode)
    console = Console()
    with console.status("in process ..."):
        local = bench_in_process(body, repeats)
    with console.status("over HTTP (six processes) ..."):
        http, memory = bench_http(body, repeats, Path(tempfile.mkdtemp(prefix="reoi-latency-")))
    overhead = http["p50_ms"] / local["p50_ms"] - 1
    total_gib = sum(memory.values()) / 2**30
    table = Table(title=f"/v1/select, mode {mode}, {plans} plans x {steps} steps, {repeats} calls")
    for col in ("path", "p50 ms", "p90 ms", "min ms"):
        table.add_column(col)
    for name, row in (("HTTP", http), ("in process", local)):
        table.add_row(name, str(row["p50_ms"]), str(row["p90_ms"]), str(row["min_ms"]))
    console.print(table)
    console.print(f"HTTP overhead at p50: {overhead:+.1%} (target <= {TARGET_OVERHEAD:.0%}); "
                  f"p50 target {TARGET_P50_MS:.0f} ms")
    console.print("stages of the median HTTP call (ms): " + ", ".join(f"{k} {v:.0f}" for k, v in http["stages_ms"].items()))
    console.print("resident memory: " + ", ".join(f"{k} {v / 2**20:.0f} MiB" for k, v in memory.items())
                  + f"; total {total_gib:.2f} GiB (target < {TARGET_RSS_GIB:.0f} GiB)")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps({
            "mode": mode, "plans": plans, "steps": steps, "repeats": repeats, "http": http, "in_process": local,
            "http_overhead": round(overhead, 4), "rss_bytes": memory, "rss_total_gib": round(total_gib, 3),
        }, indent=1) + "\n")
