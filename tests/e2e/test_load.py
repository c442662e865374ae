"""A bounded load test over the real stack (six processes, embedded backends): 32 concurrent clients for
LOAD_S seconds. Every answer is 200 with the unloaded decision or 503 with Retry-After; no timeout or
deadline escalation; one decision record per 200. The figures are printed (`pytest -s`)."""

from __future__ import annotations

import statistics
import threading
import time

import httpx
import pytest

from reoi.demo import make_scene

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

CLIENTS = 32
LOAD_S = 25.0          # clients start requests for this long; what is in flight then finishes (<= 60 s in all)


def select(client: httpx.Client, url: str, body: dict) -> httpx.Response:
    """Every request of this module goes through here (auth headers, when added, go here)."""
    return client.post(url + "/v1/select", json=body)


def _outcome(answer: dict) -> tuple:
    return answer["decision"], answer["selected"], tuple(p["status"] for p in answer["plans"])


def test_overload_gives_503s_never_false_escalations(stack):
    url = stack.urls["gateway"]
    body = make_scene(plans=4, steps=6).select_body(mode="reoi")
    with httpx.Client(timeout=120, trust_env=False, headers=stack.robot_headers) as client:
        unloaded = select(client, url, body)
    assert unloaded.status_code == 200 and unloaded.json()["reason_code"] == "verified", unloaded.text
    expected = _outcome(unloaded.json())

    results: list[tuple[int, float, dict | None, str | None]] = []   # status, seconds, answer, Retry-After
    lock = threading.Lock()
    start = time.monotonic()
    stop_at = start + LOAD_S

    def client_loop() -> None:
        pause = threading.Event()
        with httpx.Client(timeout=120, trust_env=False, headers=stack.robot_headers) as client:
            while time.monotonic() < stop_at:
                began = time.perf_counter()
                response = select(client, url, body)
                took = time.perf_counter() - began
                answer = response.json() if response.status_code == 200 else None
                retry = response.headers.get("retry-after")
                with lock:
                    results.append((response.status_code, took, answer, retry))
                if response.status_code == 503 and retry is not None:
                    pause.wait(min(float(retry), max(0.0, stop_at - time.monotonic())))

    threads = [threading.Thread(target=client_loop, daemon=True) for _ in range(CLIENTS)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=max(1.0, start + 60 - time.monotonic()))
    elapsed = time.monotonic() - start
    assert not any(t.is_alive() for t in threads), "the load test must end within 60 s"

    ok = [(took, answer) for status, took, answer, _ in results if status == 200]
    refused = [(took, retry) for status, took, _, retry in results if status == 503]
    others = [status for status, *_ in results if status not in (200, 503)]
    latencies = sorted(t for t, _ in ok)
    print(f"\n{CLIENTS} clients, {elapsed:.1f} s: {len(results)} answers, {len(ok)} x 200 "
          f"({len(ok) / elapsed:.2f}/s), {len(refused)} x 503; 200 latency median "
          f"{statistics.median(latencies) if latencies else float('nan'):.2f} s, max {max(latencies, default=0):.2f} s; "
          f"503 latency max {max((t for t, _ in refused), default=0) * 1e3:.0f} ms")
    assert others == [] and ok and refused, (others, len(ok), len(refused))
    assert all(retry is not None and int(retry) >= 0 for _, retry in refused), "every 503 carries Retry-After"
    codes = [answer["reason_code"] for _, answer in ok]
    assert codes.count("verified") == len(ok), f"overload turned into escalations: {set(codes)}"
    assert all(_outcome(answer) == expected for _, answer in ok), "an admitted request got another answer"
    records = sum(len(p.read_text().splitlines()) for p in (stack.out_dir / "decisions").glob("decisions-*.jsonl"))
    assert records == len(ok) + 1, f"{records} records for {len(ok)} + 1 answered 200s"
