"""`reoi bench-hop` (or `python -m reoi.hop_bench`): one internal hop at paper scale, JSON vs binary.

    reoi bench-hop [--plans 16] [--steps 24] [--size 224] [--repeats 5] [--json out/hop.json]

A stage-like service (`create_app` below: `shared.service.create_service_app`, so the same middleware,
auth, limits and TensorRoute as every stage) runs in its own uvicorn process on a free loopback port;
the gateway's own client (`shared.client.ServiceClient`) calls it in each encoding:

  answer:  POST /v1/rollout, a small RolloutRequest -> a RolloutResponse of K,T,S,S,3 uint8 frames
           (the world model's answer to the gateway; 58 MB at K=16, T=24, S=224)
  request: POST /v1/segment, a SegmentRequest of the K*T frames -> a tiny answer (the gateway -> a stage)

Each time covers what the gateway pays: encoding, the transfer, the service's decode and validation,
its answer, and parsing that answer. `memcpy_ms` (one copy of the payload) is the floor. Figures, not
assertions; the design target is <= 100 ms for the 58 MB hop in binary. The service gets
REOI_MAX_BODY_MB=512 (a 58 MB payload is 77 MB as base64 JSON, past the default 64 MB cap).
"""

# no `from __future__ import annotations`: FastAPI reads the routes' annotations, defined in create_app

import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from functools import lru_cache
from pathlib import Path
from typing import Optional

import numpy as np
import typer

TARGET_BINARY_MS = 100.0
ENCODINGS = ("json", "binary")


@lru_cache(maxsize=2)
def _frames(plans: int, steps: int, size: int) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (plans, steps, size, size, 3), dtype=np.uint8)


def create_app(settings=None):
    """The hop service (a uvicorn factory); FastAPI and the contracts load here, not at `reoi --help`."""
    from fastapi import APIRouter

    from shared.contracts import RolloutRequest, RolloutResponse, SegmentRequest, SegmentResponse
    from shared.service import TensorRoute, create_service_app
    from shared.settings import get_settings
    from shared.tensors import encode_array

    router = APIRouter(prefix="/v1", tags=["hop"], route_class=TensorRoute)

    @router.post("/rollout", response_model=RolloutResponse)
    def roll_out(request: RolloutRequest) -> RolloutResponse:
        """K,T frames of the observation's size (random, made once per shape)."""
        plans, steps = request.plans.shape[:2]
        return RolloutResponse(frames=encode_array(_frames(plans, steps, request.observations.shape[1])), model="hop")

    @router.post("/segment", response_model=SegmentResponse)
    def segment(request: SegmentRequest) -> SegmentResponse:
        """Decodes the images (as a stage does) and answers with no instances."""
        images = request.images.to_numpy("images")
        return SegmentResponse(id_maps=encode_array(np.zeros((0, *images.shape[1:3]), np.int32)), instances=[],
                               backend="hop")

    class Backend:
        name, model = "hop", None

    return create_service_app("hop", settings or get_settings(), lambda s: Backend(), router,
                              description="reoi bench-hop: answers and takes paper-scale frames")


def _start_service(port: int, secrets: Path) -> subprocess.Popen:
    from shared.auth import init_files

    init_files(secrets / "api_keys", secrets / "service_token")
    env = {**os.environ, "REOI_MAX_BODY_MB": "512", "REOI_SERVICE_TOKEN_FILE": str(secrets / "service_token"),
           "REOI_API_KEYS_FILE": str(secrets / "api_keys"), "REOI_LOG_LEVEL": "warning"}
    return subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "--factory", "reoi.hop_bench:create_app", "--host", "127.0.0.1",
         "--port", str(port), "--log-level", "warning"],
        env=env, stdin=subprocess.DEVNULL, start_new_session=True,
    )


def _wait_ready(url: str, process: subprocess.Popen, timeout_s: float = 60.0) -> None:
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the hop service exited with {process.returncode}")
        try:
            if httpx.get(f"{url}/healthz", timeout=1.0, trust_env=False).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        threading.Event().wait(0.1)
    raise RuntimeError(f"the hop service did not answer at {url} within {timeout_s} s")


async def _time_hops(url: str, token: str, plans: int, steps: int, size: int, repeats: int) -> dict:
    from shared.client import ServiceClient
    from shared.contracts import RolloutRequest, RolloutResponse, SegmentRequest, SegmentResponse
    from shared.tensors import encode_array

    frames = _frames(plans, steps, size)
    calls = {
        "answer": ("/v1/rollout", RolloutResponse, lambda: RolloutRequest(
            observations=encode_array(frames[0, :1]), plans=encode_array(np.zeros((plans, steps, 4), np.float32)))),
        "request": ("/v1/segment", SegmentResponse, lambda: SegmentRequest(
            images=encode_array(frames.reshape(plans * steps, size, size, 3)))),
    }
    out: dict = {}
    for encoding in ENCODINGS:
        client = ServiceClient("hop", url, 300.0, token=token, encoding=encoding)
        client.max_answer_bytes = 512 * 2**20
        try:
            for direction, (path, model, make) in calls.items():
                times = []
                for n in range(repeats + 1):  # the first is a warm-up
                    start = time.perf_counter()
                    answer = await client.post(path, make(), model)
                    if direction == "answer":
                        answer.frames.to_numpy("frames")
                    elapsed = (time.perf_counter() - start) * 1e3
                    if n:
                        times.append(elapsed)
                sent, received = client.last_bytes
                out.setdefault(direction, {})[encoding] = {
                    "p50_ms": round(statistics.median(times), 1), "min_ms": round(min(times), 1),
                    "request_bytes": sent, "answer_bytes": received,
                }
        finally:
            await client.aclose()
    return out


def memcpy_ms(array: np.ndarray, repeats: int = 5) -> float:
    """Median time of one copy of `array` (into fresh memory, as a body is)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        copy = array.copy()
        times.append((time.perf_counter() - start) * 1e3)
        del copy
    return round(statistics.median(times), 1)


def run_hop_bench(plans: int, steps: int, size: int, repeats: int) -> dict:
    from shared.auth import read_service_token
    from reoi.stack import free_port

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(prefix="reoi-hop-") as secrets:
        process = _start_service(port, Path(secrets))
        try:
            _wait_ready(url, process)
            hops = asyncio.run(_time_hops(url, read_service_token(Path(secrets) / "service_token"), plans, steps,
                                          size, repeats))
        finally:
            process.terminate()
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    frames = _frames(plans, steps, size)
    return {"plans": plans, "steps": steps, "size": size, "repeats": repeats, "payload_bytes": frames.nbytes,
            "memcpy_ms": memcpy_ms(frames), "target_binary_ms": TARGET_BINARY_MS, **hops}


def bench_hop(
    plans: int = typer.Option(16, help="K plans (paper: 16)"),
    steps: int = typer.Option(24, help="T steps per plan (paper: 24)"),
    size: int = typer.Option(224, help="frame side in pixels (paper: 224)"),
    repeats: int = typer.Option(5, help="timed calls per direction and encoding (after one warm-up)"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="also write the figures here"),
) -> None:
    """One internal hop of K x T frames over loopback HTTP, JSON (base64) vs binary tensor bodies."""
    figures = run_hop_bench(plans, steps, size, repeats)
    mb = figures["payload_bytes"] / 1e6
    typer.echo(f"hop of {plans}x{steps} frames of {size}x{size}x3 = {mb:.1f} MB; memcpy {figures['memcpy_ms']} ms")
    for direction in ("answer", "request"):
        for encoding in ENCODINGS:
            row = figures[direction][encoding]
            wire_mb = max(row["request_bytes"], row["answer_bytes"]) / 1e6
            typer.echo(f"  {direction:7s} {encoding:6s}: p50 {row['p50_ms']:8.1f} ms  min {row['min_ms']:8.1f} ms  "
                       f"({wire_mb:.1f} MB on the wire)")
    typer.echo(f"target: binary <= {TARGET_BINARY_MS:.0f} ms")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(figures, indent=1) + "\n")


if __name__ == "__main__":  # pragma: no cover
    typer.run(bench_hop)
