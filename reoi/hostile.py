"""Hostile input against a gateway, timed: `python -m reoi.hostile [--url http://127.0.0.1:8000]`.

Two requests of issue 13, each while /healthz is polled every 20 ms:
  - the PNG bomb: a 1.5 MB base64 PNG whose header declares 20000x20000 RGB (1.2 GB once decoded);
  - a 70 MiB chunked body (no Content-Length).
Both must get a 4xx at once (the pixel cap reads the header; the body limit counts the stream) while
/healthz keeps answering. Without --url a gateway is started alone on a free loopback port (no stage
is needed: neither request gets that far) and stopped afterwards. Prints one line per request.
"""

from __future__ import annotations

import argparse
import os
import base64
import json
import struct
import tempfile
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import httpx

BOMB_SIDE = 20000
CHUNKED_MIB = 70
HEALTHZ_EVERY_S = 0.02


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _zeros_zlib(total: int, block: int = 2**20) -> bytes:
    """A valid zlib stream of `total` zero bytes, built in milliseconds: after a full flush deflate
    restarts, so every full block compresses to the same bytes; the Adler-32 of n zeros is n mod 65521 << 16 | 1."""
    compressor = zlib.compressobj(9)
    zeros = bytes(block)
    first = compressor.compress(zeros) + compressor.flush(zlib.Z_FULL_FLUSH)
    steady = compressor.compress(zeros) + compressor.flush(zlib.Z_FULL_FLUSH)
    blocks, rest = divmod(total, block)
    tail = compressor.compress(bytes(rest)) + compressor.flush(zlib.Z_FINISH)
    body = first + steady * (blocks - 1) + tail[:-4]
    return body + struct.pack(">I", ((total % 65521) << 16) | 1)


def png_bomb(width: int = BOMB_SIDE, height: int = BOMB_SIDE) -> bytes:
    """A valid 8-bit RGB PNG of width x height black pixels: about 1.1 MB for 20000x20000."""
    raw_size = height * (1 + 3 * width)  # a filter byte per row, then RGB
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", _zeros_zlib(raw_size))
            + _chunk(b"IEND", b""))


def bomb_body() -> bytes:
    observation = base64.b64encode(png_bomb()).decode("ascii")
    return json.dumps({"observation": observation, "plans": [[[0.0, 0.0, 0.3, 0.0]]]}).encode()


def chunked_body(mib: int = CHUNKED_MIB):
    """A generator body (httpx sends it chunked, without Content-Length): 1 MiB pieces of a JSON string."""
    yield b'{"observation": "'
    piece = b"A" * 2**20
    for _ in range(mib):
        yield piece
    yield b'", "plans": [[[0, 0, 0.3, 0]]]}'


@dataclass
class Probe:
    """One hostile request and the /healthz latencies measured while it ran."""

    name: str
    status: int | None = None
    seconds: float = 0.0
    error: str | None = None
    healthz_ms: list[float] = field(default_factory=list)
    healthz_status: set[int] = field(default_factory=set)

    def line(self) -> str:
        worst = max(self.healthz_ms, default=float("nan"))
        return (f"{self.name}: HTTP {self.status} in {self.seconds * 1e3:.0f} ms{f' ({self.error})' if self.error else ''}; "
                f"/healthz {len(self.healthz_ms)} probes meanwhile, worst {worst:.1f} ms, statuses {sorted(self.healthz_status)}")


def probe(url: str, name: str, content, headers: dict | None = None) -> Probe:
    """POST `content` to `url`/v1/select while another thread polls /healthz."""
    result = Probe(name)
    done, polling = threading.Event(), threading.Event()

    def poll() -> None:
        with httpx.Client(timeout=5.0, trust_env=False) as client:
            try:
                client.get(f"{url}/healthz")  # connect first: the timed probes measure the answer, not the handshake
            except httpx.HTTPError:
                pass
            polling.set()
            while not done.is_set():
                start = time.perf_counter()
                try:
                    result.healthz_status.add(client.get(f"{url}/healthz").status_code)
                except httpx.HTTPError:
                    result.healthz_status.add(0)
                result.healthz_ms.append((time.perf_counter() - start) * 1e3)
                done.wait(HEALTHZ_EVERY_S)

    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    polling.wait(10)
    start = time.perf_counter()
    try:
        with httpx.Client(timeout=60.0, trust_env=False) as client:
            response = client.post(f"{url}/v1/select", content=content,
                                   headers={"content-type": "application/json", **(headers or {})})
            result.status = response.status_code
            result.error = response.text[:160] if response.status_code >= 400 else None
    except httpx.HTTPError as exc:
        result.error = f"{type(exc).__name__}: {exc}"
    result.seconds = time.perf_counter() - start
    done.set()
    poller.join(timeout=10)
    return result


def run(url: str, headers: dict | None = None) -> list[Probe]:
    """`headers`: the robot's credentials (without them the gateway answers 401 before any limit is reached)."""
    body = bomb_body()
    return [probe(url, f"PNG bomb ({len(body) / 1e6:.1f} MB body, {BOMB_SIDE}x{BOMB_SIDE} declared)", body, headers),
            probe(url, f"{CHUNKED_MIB} MiB chunked body", chunked_body(), headers)]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", help="a running gateway; default: start one alone on a free port")
    parser.add_argument("--api-key", default=os.environ.get("REOI_API_KEY"),
                        help="robot key for --url (default: $REOI_API_KEY; `reoi keys add NAME`)")
    args = parser.parse_args(argv)
    if args.url:
        probes = run(args.url.rstrip("/"), {"Authorization": f"Bearer {args.api_key}"} if args.api_key else None)
    else:
        from reoi.stack import Stack, free_port

        with tempfile.TemporaryDirectory() as tmp:
            stack = Stack(["gateway"], ports={"gateway": free_port()}, log_dir=Path(tmp),
                          env={"REOI_RECORD_DIR": str(Path(tmp) / "decisions")})
            stack.start()
            try:
                wait_alive(stack.urls["gateway"], stack)
                pid = stack.services["gateway"].process.pid
                before = rss_mb(pid)
                probes = run(stack.urls["gateway"], stack.robot_headers)
                print(f"gateway memory (VmRSS): {before:.0f} MB before, {rss_mb(pid):.0f} MB after, "
                      f"peak {rss_mb(pid, 'VmHWM'):.0f} MB")
            finally:
                stack.stop()
    for p in probes:
        print(p.line())


def rss_mb(pid: int, key: str = "VmRSS") -> float:
    """A process's resident memory (or its peak, VmHWM) in MB, from /proc (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    return float("nan")


def wait_alive(url: str, stack=None, timeout_s: float = 60.0) -> None:
    """Until `url`/readyz names the gateway's loaded backend (a lone gateway is never ready: no stages)."""
    deadline = time.monotonic() + timeout_s
    pause = threading.Event()
    with httpx.Client(timeout=2.0, trust_env=False) as client:
        while time.monotonic() < deadline:
            if stack is not None:
                stack.check_alive()
            try:
                if client.get(f"{url}/readyz").json().get("backend") is not None:
                    return
            except (httpx.HTTPError, ValueError):
                pass
            pause.wait(0.1)
    raise TimeoutError(f"{url}/healthz did not answer within {timeout_s} s")


if __name__ == "__main__":
    main()
