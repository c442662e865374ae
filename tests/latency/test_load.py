"""reoi bench-latency's parts: the concurrency runner, payload sizing per hop, engines and options;
reoi bench-hop at a small scale."""

from __future__ import annotations

import asyncio
import itertools
import os
import threading

import pytest
from typer.testing import CliRunner

from gateway.flow import ReoiFlow
from reoi.cli import app
from reoi.load import ENGINES, parse_env, parse_levels, run_concurrency
from reoi.payload import SizingStages, totals
from shared.contracts import SelectRequest
from shared.settings import Settings
from tests.gateway.fakes import FakeStages, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 3


class Answer:
    def __init__(self, status_code: int):
        self.status_code = status_code


class Gate:
    """A fake gateway admitting every other request (200), refusing the rest (503), failing none."""

    def __init__(self):
        self.count, self.lock, self.bodies, self.closed = itertools.count(), threading.Lock(), [], 0

    def make_client(self):
        gate = self

        class Client:
            def post(self, path, json):
                with gate.lock:
                    n = next(gate.count)
                    gate.bodies.append((path, json))
                return Answer(200 if n % 2 == 0 else 503)

            def close(self):
                gate.closed += 1

        return Client()


def test_concurrency_counts_every_status_and_times_the_200s():
    gate = Gate()
    row = run_concurrency(gate.make_client, {"plans": 1}, clients=4, calls=3)
    assert row["clients"] == 4 and row["requests"] == 12 and gate.closed == 4
    assert row["statuses"] == {"200": 6, "503": 6}
    assert row["throughput_rps"] > 0 and row["p50_ms"] is not None and row["p95_ms"] >= row["p50_ms"]
    assert all(path == "/v1/select" and body == {"plans": 1} for path, body in gate.bodies)


def test_concurrency_without_a_200_reports_no_latency_and_counts_errors():
    def broken():
        class Client:
            def post(self, path, json):
                raise ConnectionError("refused")
        return Client()

    row = run_concurrency(broken, {}, clients=2, calls=2)
    assert row["statuses"] == {"error": 4} and row["p50_ms"] is None and row["throughput_rps"] == 0


def test_levels_and_env_parse_or_say_why_not():
    assert parse_levels("1,4, 8") == [1, 4, 8]
    assert parse_env(["REOI_GATEWAY_MAX_QUEUE=16", "A=b=c"]) == {"REOI_GATEWAY_MAX_QUEUE": "16", "A": "b=c"}
    for bad in ("0,2", "x", ""):
        with pytest.raises(ValueError):
            parse_levels(bad)
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_env(["NOEQUALS"])


def test_payload_sizes_cover_every_stage_call_in_both_encodings():
    sizing = SizingStages(FakeStages())
    request = SelectRequest(observation=observation_png(), plans=PLANS)
    answer = asyncio.run(ReoiFlow(sizing, Settings(distractor_frame_k=5)).select(request))
    assert answer.decision == "execute", "sizing does not change the decision"
    calls = [hop["call"] for hop in sizing.hops]
    assert calls.count("rollout") == 2 and {"segment", "depth", "distractors", "inpaint", "verify"} <= set(calls)
    verify = next(h for h in sizing.hops if h["call"] == "verify")
    frames_bytes = 3 * 6 * 64 * 64 * 3
    assert frames_bytes < verify["binary"]["request"] < verify["json"]["request"], "base64 is a third larger"
    total = totals(sizing.hops)
    assert total["binary"] < total["json"]


def test_the_engine_option_knows_local_and_ray_and_names_the_choices():
    assert list(ENGINES) == ["local", "ray"]
    result = CliRunner().invoke(app, ["bench-latency", "--engine", "local,kubernetes", "--repeats", "1"])
    assert result.exit_code == 2 and "local, ray" in result.output
    result = CliRunner().invoke(app, ["bench-latency", "--encodings", "xml", "--repeats", "1"])
    assert result.exit_code == 2 and "json, binary" in result.output


@pytest.mark.e2e
def test_the_hop_bench_times_both_encodings_and_directions():
    from reoi.hop_bench import run_hop_bench

    figures = run_hop_bench(plans=2, steps=3, size=16, repeats=1)
    payload = 2 * 3 * 16 * 16 * 3
    assert figures["payload_bytes"] == payload
    for direction, key in (("answer", "answer_bytes"), ("request", "request_bytes")):
        binary, plain = figures[direction]["binary"], figures[direction]["json"]
        assert payload <= binary[key] < plain[key] and binary["p50_ms"] > 0 and plain["p50_ms"] > 0


@pytest.mark.slow
def test_the_in_process_bench_charges_cpu_time_to_every_stage_call():
    from reoi.demo import make_scene
    from reoi.latency import bench_in_process

    body = make_scene(plans=2, steps=4).select_body(mode="reoi")
    figures, hops = bench_in_process(body, repeats=1)
    cpu = figures["stages_cpu_ms"]
    wall = figures["stages_ms"]
    stage_calls = {k for k in wall if k not in ("composite", "total")}
    assert stage_calls <= set(cpu), f"every stage call is charged: {sorted(cpu)} vs {sorted(wall)}"
    assert {"rollout_plans", "depth_frames", "verify"} <= set(cpu) and all(v >= 0 for v in cpu.values())
    assert cpu["rollout_plans"] > 0


def test_stack_cpu_counts_the_processes_cpu_and_skips_gone_ones():
    from reoi.latency import cpu_seconds

    before = cpu_seconds([os.getpid(), 2**22 + 7])  # a pid above Linux's pid_max: gone
    deadline = before + 0.05
    while cpu_seconds([os.getpid()]) < deadline:  # burn a little CPU, bounded by the clock ticks it reads
        sum(range(10_000))
    assert cpu_seconds([os.getpid()]) >= deadline and cpu_seconds([2**22 + 7]) == 0


def test_cpu_per_request_splits_by_process():
    from reoi.latency import cpu_per_request

    got = cpu_per_request({"gateway": 1.0, "depth": 2.0}, {"gateway": 1.5, "depth": 4.0}, 10)
    assert got == {"stack_cpu_ms_per_request": 250.0, "cpu_ms_per_request_by_process": {"gateway": 50.0, "depth": 200.0}}


def test_the_report_states_the_cpu_ceiling_of_concurrent_robots():
    from rich.console import Console

    from reoi.latency import ENCODINGS, report

    console = Console(record=True, width=200)
    http = {"p50_ms": 700.0, "p90_ms": 800.0, "min_ms": 600.0, "stages_ms": {"rollout_plans": 385.0},
            "stack_cpu_ms_per_request": 950.0}
    local = {**http, "p50_ms": 680.0, "stages_cpu_ms": {"rollout_plans": 380.0}}
    hops = [{"call": "rollout", **{e: {"request": 1, "response": 2} for e in ENCODINGS}}]
    figures = report(console, "reoi", 8, 8, 10, "local", local, {"binary": http}, hops, [], {"gateway": 2**20})
    text = console.export_text()
    cores = os.cpu_count() or 1
    assert f"{cores * 700 / 950:.2f}x one robot" in text and "rollout_plans 380" in text
    assert figures["http"]["stack_cpu_ms_per_request"] == 950.0


def test_the_ray_engine_finds_each_live_replica_pid():
    from reoi.load import replica_pids

    actors = {
        "a": {"Name": "SERVE_REPLICA::gateway#gateway#x1", "State": "ALIVE", "Pid": 11},
        "b": {"Name": "SERVE_REPLICA::depth#depth#y1", "State": "ALIVE", "Pid": 12},
        "c": {"Name": "SERVE_REPLICA::depth#depth#y2", "State": "ALIVE", "Pid": 13},
        "d": {"Name": "SERVE_REPLICA::verifier#verifier#z1", "State": "DEAD", "Pid": 14},
        "e": {"Name": "SERVE_CONTROLLER_ACTOR", "State": "ALIVE", "Pid": 15},
    }
    assert replica_pids(actors) == {"depth": 12, "depth#2": 13, "gateway": 11}


def test_paired_calls_alternate_their_order_and_give_the_median_ratio(monkeypatch):
    """time_calls with an in-process path beside it: HTTP first on even calls, in process first on odd ones; the
    paired overhead is the median over the pairs of HTTP / in process - 1."""
    from reoi import latency

    order, clock = [], [0.0]
    http_ms, local_ms = iter([110.0, 120.0, 105.0, 130.0]), iter([100.0, 100.0, 100.0, 100.0])

    class Response:
        status_code = 200

        def raise_for_status(self):
            pass

        def json(self):
            return {"timings_ms": {"total": 1.0}}

    class Client:
        def post(self, path, json):
            order.append("http")
            clock[0] += next(http_ms) / 1e3
            return Response()

    class Local:
        def call(self):
            order.append("local")
            return next(local_ms)

    monkeypatch.setattr(latency.time, "perf_counter", lambda: clock[0])
    figures = latency.time_calls(Client(), {}, 4, paired=Local())
    assert order == ["http", "local", "local", "http", "http", "local", "local", "http"]
    assert figures["paired_overhead"] == pytest.approx(0.15)   # ratios 0.10, 0.20, 0.05, 0.30
    assert figures["p50_ms"] == pytest.approx(115.0)
