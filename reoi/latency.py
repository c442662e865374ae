"""`reoi bench-latency`: how fast one `/v1/select` answers, under load too, and what each hop carries.

    reoi bench-latency [--repeats 20] [--plans 8] [--steps 8] [--mode reoi] [--encodings json,binary]
                       [--concurrency 1,4,8] [--calls 4] [--engine local[,ray]] [--env KEY=VALUE ...] [--json out.json]

http:        the stack on an engine (reoi.load.ENGINES; `local`: the six processes of reoi.stack.Stack on
             free loopback ports; `ray`: Ray Serve on a local two-node cluster), timed around the robot's POST,
             once per stage encoding on the first engine (REOI_STAGE_ENCODING: json = base64 tensors, binary =
             shared.wire bodies); `http` is the last one. Further engines (`--engine local,ray`) run with the last
             encoding and the same robots: `engines` in the JSON, a table of them.
in-process:  ReoiFlow over gateway.local.LocalStages: the same backends called directly, no HTTP and
             no encoding between stages (what "calling the same stages in one process" costs). Its calls
             are interleaved with the HTTP calls of the first engine's last encoding, one beside each (the
             order alternating), so that the machine's drift during a run moves both alike:
             `http_overhead` compares the two p50s, `http_overhead_paired` is the median over the pairs.
payload:     request and answer bytes of every stage call of one request, in both encodings (reoi.payload).
concurrency: with --concurrency, on the last encoding's stack: that many robots at once (reoi.load), each
             with throughput, p50/p95 of its 200 answers and the count of every status. The gateway's
             admission limits (gateway_max_in_flight=2, gateway_max_queue=2 by default) answer 503 beyond
             them; raise them with --env REOI_GATEWAY_MAX_QUEUE=16 (the JSON records `env`).
Prints p50 / p90 / min, the HTTP overhead, the median call's stage timings, and the resident memory
(VmRSS) of every process after the runs. One warm-up call each is not counted (in time or CPU). Figures, not
assertions: run it on an otherwise idle machine; the targets are p50 <= 450 ms for 8 plans x 8 steps,
HTTP overhead <= 5 %, p50 <= 5 s for 32 x 32, 8 robots >= 1.8x the throughput of one, and the whole stack
under 4 GiB resident.
"""

from __future__ import annotations

import asyncio
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Optional

import typer

TARGET_P50_MS = 450.0
TARGET_OVERHEAD = 0.05
TARGET_RSS_GIB = 4.0
ENCODINGS = ("json", "binary")


def rss_bytes(pid: int) -> int:
    """Resident set size of a process (Linux /proc), 0 if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return 0


def cpu_seconds(pids) -> float:
    """User + system CPU seconds the processes have used so far (Linux /proc; a process gone counts 0)."""
    return sum(cpu_by_process({pid: pid for pid in pids}).values())


def cpu_by_process(pids: dict[str, int]) -> dict[str, float]:
    """name -> user + system CPU seconds of that process so far (Linux /proc; 0 when it is gone)."""
    out = {}
    for name, pid in pids.items():
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            out[name] = 0.0
            continue
        out[name] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime (stat 14, 15)
    return out


def cpu_per_request(before: dict[str, float], after: dict[str, float], requests: int) -> dict:
    """CPU ms per request of all processes, and of each, between two cpu_by_process readings."""
    each = {name: round((after[name] - before[name]) / requests * 1e3, 1) for name in after}
    return {"stack_cpu_ms_per_request": round(sum(each.values()), 1), "cpu_ms_per_request_by_process": each}


def summarize(times_ms: list[float], timings: list[dict]) -> dict:
    ordered = sorted(times_ms)
    mid = min(range(len(times_ms)), key=lambda i: abs(times_ms[i] - statistics.median(times_ms)))
    return {
        "p50_ms": round(statistics.median(times_ms), 1),
        "p90_ms": round(ordered[min(len(ordered) - 1, int(0.9 * len(ordered)))], 1),
        "min_ms": round(ordered[0], 1),
        "stages_ms": timings[mid],
    }


def overlap(stages_ms: dict) -> dict | None:
    """How much of steps 5-7 ran at the same time in a pipelined request (its timings have `predict`): the summed
    wall ms of the chunks' rollout, segment, depth and composite calls over predict's wall ms; None if not pipelined."""
    if not stages_ms.get("predict"):
        return None
    busy = sum(stages_ms.get(k, 0.0) for k in ("rollout_plans", "segment_frames", "depth_frames", "composite"))
    return {"stages_ms": round(busy, 1), "predict_ms": stages_ms["predict"], "overlap": round(busy / stages_ms["predict"], 3)}


def time_calls(client, body: dict, repeats: int, paired: "InProcess | None" = None) -> dict:
    """Time `repeats` POSTs. With `paired`, each has one in-process call beside it (after it on even calls, before
    it on odd ones), so that a drift of the machine's speed during the run moves both paths alike: `paired_overhead`
    is the median over the pairs of HTTP / in process - 1."""
    times, timings, ratios = [], [], []
    for n in range(repeats):
        local_first = paired is not None and n % 2 == 1
        local = paired.call() if local_first else None
        start = time.perf_counter()
        response = client.post("/v1/select", json=body)
        elapsed = (time.perf_counter() - start) * 1e3
        response.raise_for_status()
        times.append(elapsed)
        timings.append(response.json()["timings_ms"])
        if paired is not None:
            local = local if local_first else paired.call()
            ratios.append(elapsed / local - 1)
    figures = summarize(times, timings)
    if ratios:
        figures["paired_overhead"] = round(statistics.median(ratios), 4)
    return figures


def bench_http(body: dict, repeats: int, out: Path, engine: str = "local", encoding: str = "binary",
               env: dict[str, str] | None = None, levels: list[int] = (), calls: int = 4,
               paired: "InProcess | None" = None) -> tuple[dict, dict[str, int], list[dict]]:
    """(figures, resident bytes per process, concurrency entries) of one stack on `engine`; with `paired`, its timed
    calls are interleaved with in-process ones (time_calls)."""
    import httpx

    from reoi.load import ENGINES, run_concurrency

    with ENGINES[engine](out, {"REOI_STAGE_ENCODING": encoding, **(env or {})}) as running:
        def client() -> httpx.Client:
            return httpx.Client(base_url=running.gateway_url, timeout=300, trust_env=False,
                                headers=running.robot_headers)

        with client() as one:
            one.post("/v1/select", json=body).raise_for_status()  # warm-up, not counted: the first call costs
            before = cpu_by_process(running.pids)                 # about 0.25 s more CPU (lazy loads, first kernels)
            figures = time_calls(one, body, repeats, paired)
            figures.update(cpu_per_request(before, cpu_by_process(running.pids), repeats))
        load = []
        for clients in levels:
            before = cpu_by_process(running.pids)
            load.append(run_concurrency(client, body, clients, calls))
            load[-1].update(cpu_per_request(before, cpu_by_process(running.pids), load[-1]["requests"]))
        memory = {name: rss_bytes(pid) for name, pid in running.pids.items()}
    return figures, memory, load


def cpu_timed_stages(settings):
    """gateway.local.LocalStages whose every stage call also records its CPU milliseconds (time.thread_time of the
    worker thread that runs it, plus that of the backend's side threads, shared.side_threads: what the stage costs,
    less disturbed by other processes than wall time; torch's extra intra-op threads, with more than one, are not
    counted) in `.cpu_ms`: stage key -> list, one per call."""
    from gateway.imagine import STAGE
    from gateway.local import LocalStages
    from shared.side_threads import side_cpu

    class CpuTimedStages(LocalStages):
        def __init__(self, settings):
            super().__init__(settings)
            self.cpu_ms: dict[str, list[float]] = {}
            for serving in self.servings.values():
                for method in ("rollout", "segment", "inpaint", "estimate", "identify_distractors", "verify"):
                    if hasattr(serving, method):
                        setattr(serving, method, self._charged(getattr(serving, method)))

        def _charged(self, operation):
            def run(request):
                start = time.thread_time()
                with side_cpu() as side:
                    try:
                        return operation(request)
                    finally:
                        key = STAGE.get() or operation.__name__
                        spent = time.thread_time() - start + side.seconds
                        self.cpu_ms.setdefault(key, []).append(round(spent * 1e3, 1))
            return run

    return CpuTimedStages(settings)


def _in_process_flow():
    """The in-process flow, sending the verifier what a gateway would after reading its info (frames or not)."""
    from gateway.agreement import reads_frames
    from gateway.flow import ReoiFlow
    from shared.settings import Settings

    settings = Settings()
    stages = cpu_timed_stages(settings)
    frames = reads_frames(asyncio.run(stages.stage_infos()).get("verifier"))
    return ReoiFlow(stages, settings, verify_frames=frames), settings


class InProcess:
    """The in-process path, one select at a time: ReoiFlow over CPU-timed LocalStages (the backends load here).
    `call()` times one request (a warm-up is made first, not counted); `figures()` summarises the counted calls;
    `hops()` sizes every stage call of one more, untimed, request in both encodings."""

    def __init__(self, body: dict):
        from shared.contracts import SelectRequest

        self.flow, self.settings = _in_process_flow()
        self.request = SelectRequest(**body)
        self.times: list[float] = []
        self.timings: list[dict] = []
        self.cpu: list[dict] = []
        self.call(counted=False)

    def call(self, counted: bool = True) -> float:
        """One select in process -> its wall ms; a stage called in chunks (gateway.pipeline) counts their sum."""
        self.flow.stages.cpu_ms.clear()
        start = time.perf_counter()
        answer = asyncio.run(self.flow.select(self.request))
        elapsed = (time.perf_counter() - start) * 1e3
        if counted:
            self.times.append(elapsed)
            self.timings.append(answer.timings_ms)
            self.cpu.append({k: sum(v) for k, v in self.flow.stages.cpu_ms.items()})
        return elapsed

    def figures(self) -> dict:
        figures = summarize(self.times, self.timings)
        figures["stages_cpu_ms"] = {key: round(statistics.median(c.get(key, 0.0) for c in self.cpu), 1)
                                    for key in self.cpu[0]}
        return figures

    def hops(self) -> list[dict]:
        from gateway.flow import ReoiFlow
        from reoi.payload import SizingStages

        sizing = SizingStages(self.flow.stages)
        asyncio.run(ReoiFlow(sizing, self.settings, verify_frames=self.flow.verify_frames).select(self.request))
        return sizing.hops


def bench_in_process(body: dict, repeats: int) -> tuple[dict, list[dict]]:
    """(figures, payload bytes of every stage call of one more, untimed, request), the calls one after another."""
    local = InProcess(body)
    for _ in range(repeats):
        local.call()
    return local.figures(), local.hops()


def _split(text: str, known: tuple[str, ...], what: str) -> list[str]:
    items = [part.strip() for part in text.split(",") if part.strip()]
    if not items or set(items) - set(known):
        raise typer.BadParameter(f"{what} must be a comma list of {', '.join(known)}; got {text!r}")
    return items


def bench_latency(
    repeats: int = typer.Option(20, help="timed calls per path (after one warm-up)"),
    plans: int = typer.Option(8, help="K candidate plans"),
    steps: int = typer.Option(8, help="T steps per plan"),
    mode: str = typer.Option("reoi", help="reoi | direct | trust_region"),
    seed: int = typer.Option(None, help="demo scene seed (default: the demo's)"),
    encodings: str = typer.Option("binary", help="stage encodings to time over HTTP, one stack each: json,binary"),
    concurrency: Optional[str] = typer.Option(None, help="also load the stack with this many robots at once: 1,4,8"),
    calls: int = typer.Option(4, min=1, help="--concurrency: requests each robot sends, one after another"),
    engine: str = typer.Option("local", help="what runs the stack: local, ray (the `ray` extra), or a comma list "
                               "(local,ray) to compare them in the same run (reoi.load.ENGINES)"),
    env: list[str] = typer.Option([], "--env", help="KEY=VALUE for the stack's processes (repeatable), e.g. "
                                  "REOI_GATEWAY_MAX_QUEUE=16 for a concurrency run past the admission limits"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="also write the figures here"),
) -> None:
    """Latency of /v1/select over HTTP vs in process, under concurrency, payload per hop, resident memory."""
    from rich.console import Console

    from reoi.demo import DEMO_SEED, make_scene
    from reoi.load import ENGINES, parse_env, parse_levels

    engines = _split(engine, tuple(ENGINES), "--engine")
    wanted = _split(encodings, ENCODINGS, "--encodings")
    try:
        levels, extra_env = (parse_levels(concurrency) if concurrency else []), parse_env(env)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None
    body = make_scene(seed=DEMO_SEED if seed is None else seed, plans=plans, steps=steps).select_body(mode=mode)
    console = Console()
    with console.status("in process: loading the backends ..."):
        in_process = InProcess(body)
    by_encoding, load, memory = {}, [], {}
    for n, encoding in enumerate(wanted):  # every encoding on the first engine; the last one paired with in process
        last = n == len(wanted) - 1
        with console.status(f"over HTTP ({engines[0]}, {encoding} stage bodies){', and in process' * last} ..."):
            by_encoding[encoding], memory, found = bench_http(
                body, repeats, Path(tempfile.mkdtemp(prefix="reoi-latency-")), engines[0], encoding, extra_env,
                levels if last else [], calls, paired=in_process if last else None)
        load = found or load
    local, hops = in_process.figures(), in_process.hops()
    by_engine = {engines[0]: {"http": by_encoding[wanted[-1]], "concurrency": load, "rss_bytes": memory}}
    for other in engines[1:]:  # the others with the last encoding, the same calls and robots
        with console.status(f"over HTTP ({other}, {wanted[-1]} stage bodies) ..."):
            http, rss, found = bench_http(body, repeats, Path(tempfile.mkdtemp(prefix="reoi-latency-")), other,
                                          wanted[-1], extra_env, levels, calls)
        by_engine[other] = {"http": http, "concurrency": found, "rss_bytes": rss}
    figures = report(console, mode, plans, steps, repeats, engines[0], local, by_encoding, hops, load, memory)
    if len(by_engine) > 1:
        figures["engines"] = engine_table(console, by_engine, local)
    figures["env"] = extra_env
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(figures, indent=1) + "\n")


def engine_table(console, by_engine: dict[str, dict], local: dict) -> dict:
    """Print one row per engine (p50, overhead over in process, throughput per robot count, CPU, memory); -> the
    `engines` JSON: per engine its http figures, concurrency entries and resident bytes."""
    from rich.table import Table

    table = Table(title="engines (same request, same stage encoding)")
    for col in ("engine", "p50 ms", "over in process", "answers/s by robots", "CPU ms/request", "memory GiB"):
        table.add_column(col)
    for name, run in by_engine.items():
        http = run["http"]
        rates = ", ".join(f"{row['clients']}: {row['throughput_rps']}" for row in run["concurrency"]) or "-"
        table.add_row(name, str(http["p50_ms"]), f"{http['p50_ms'] / local['p50_ms'] - 1:+.1%}", rates,
                      str(http.get("stack_cpu_ms_per_request")), f"{sum(run['rss_bytes'].values()) / 2**30:.2f}")
    console.print(table)
    return by_engine


def report(console, mode: str, plans: int, steps: int, repeats: int, engine: str, local: dict, by_encoding: dict,
           hops: list[dict], load: list[dict], memory: dict[str, int]) -> dict:
    """Print the tables; -> the JSON figures."""
    from rich.table import Table

    from reoi.payload import totals

    http = by_encoding[list(by_encoding)[-1]]
    overhead = http["p50_ms"] / local["p50_ms"] - 1
    total_gib = sum(memory.values()) / 2**30
    table = Table(title=f"/v1/select, mode {mode}, {plans} plans x {steps} steps, {repeats} calls, engine {engine}")
    for col in ("path", "p50 ms", "p90 ms", "min ms"):
        table.add_column(col)
    for name, row in [*((f"HTTP, {enc} stage bodies", row) for enc, row in by_encoding.items()), ("in process", local)]:
        table.add_row(name, str(row["p50_ms"]), str(row["p90_ms"]), str(row["min_ms"]))
    console.print(table)
    paired = http.get("paired_overhead")
    console.print(f"HTTP overhead at p50: {overhead:+.1%} (target <= {TARGET_OVERHEAD:.0%})"
                  + (f"; median of the {repeats} interleaved pairs: {paired:+.1%}" if paired is not None else "")
                  + f"; p50 target {TARGET_P50_MS:.0f} ms")
    console.print("stages of the median HTTP call (ms): " + ", ".join(f"{k} {v:.0f}" for k, v in http["stages_ms"].items()))
    if (lap := overlap(http["stages_ms"])) is not None:
        console.print(f"pipelined plans (gateway.pipeline): rollout, segment, depth and composite of the chunks "
                      f"took {lap['stages_ms']:.0f} ms of stage time in {lap['predict_ms']:.0f} ms (overlap "
                      f"{lap['overlap']:.2f}x)")
    cpu_ms, cores = http.get("stack_cpu_ms_per_request"), os.cpu_count() or 1
    if cpu_ms:  # throughput can grow with robots only until the cores are full: ceiling = cores / CPU per request
        console.print(f"CPU of all processes per request: {cpu_ms:.0f} ms at {http['p50_ms']:.0f} ms p50: on {cores} "
                      f"cores, many robots get at most {cores * 1e3 / cpu_ms:.2f}/s = "
                      f"{cores * http['p50_ms'] / cpu_ms:.2f}x one robot (target >= 1.8x); by process: "
                      + ", ".join(f"{k} {v:.0f}" for k, v in http.get("cpu_ms_per_request_by_process", {}).items()))
    console.print("in process, median CPU time per stage (ms): "
                  + ", ".join(f"{k} {v:.0f}" for k, v in local.get("stages_cpu_ms", {}).items()))
    sizes = Table(title="payload bytes per hop (request / answer)")
    for col in ("call", "json", "binary"):
        sizes.add_column(col)
    for hop in hops:
        sizes.add_row(hop["call"], *(f"{hop[e]['request']:,} / {hop[e]['response']:,}" for e in ENCODINGS))
    all_hops = totals(hops)
    sizes.add_row("all", *(f"{all_hops[e]:,}" for e in ENCODINGS))
    console.print(sizes)
    if load:
        loaded = Table(title="concurrent robots")
        for col in ("clients", "requests", "200/s", "p50 ms", "p95 ms", "CPU ms/request", "statuses"):
            loaded.add_column(col)
        for row in load:
            loaded.add_row(str(row["clients"]), str(row["requests"]), str(row["throughput_rps"]), str(row["p50_ms"]),
                           str(row["p95_ms"]), str(row.get("stack_cpu_ms_per_request")),
                           ", ".join(f"{k}: {v}" for k, v in row["statuses"].items()))
        console.print(loaded)
    console.print("resident memory: " + ", ".join(f"{k} {v / 2**20:.0f} MiB" for k, v in memory.items())
                  + f"; total {total_gib:.2f} GiB (target < {TARGET_RSS_GIB:.0f} GiB)")
    return {
        "mode": mode, "plans": plans, "steps": steps, "repeats": repeats, "engine": engine,
        "overlap": overlap(http["stages_ms"]), "http": http, "http_encoding": list(by_encoding)[-1], "http_by_encoding": by_encoding, "in_process": local, "http_overhead": round(overhead, 4),
        "http_overhead_paired": http.get("paired_overhead"),
        "payload_bytes": {"hops": hops, "total": all_hops}, "concurrency": load,
        "rss_bytes": memory, "rss_total_gib": round(total_gib, 3),
    }
