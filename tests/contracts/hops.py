"""Recorded hops: what the gateway sent each stage and what the stage answered, as JSON files.

    recordings/manifest.json                      scene seed, K, T, backends, how to regenerate
    recordings/<mode>/select.json.gz              {"request": SelectRequest, "response": SelectResponse}
    recordings/<mode>/NN_<service>_<op>.json.gz   {"service", "path", "status", "request", "response"}

Hops are numbered in the order the gateway started them. The JSON is gzipped (tensors are base64
and id maps are mostly zeros: ~10x smaller); read one with `zcat FILE | python -m json.tool`.

`RecordingTransport` captures hops (recorder side); `replay_transports` answers the gateway from
them through httpx.MockTransport (consumer side), matching a request to a recording by service,
path and the shapes of its tensors, so the replayed answer is the one recorded for that call.
Faults (500, timeout, garbage) can be injected per (service, path).
"""

from __future__ import annotations

import gzip
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import httpx

from shared import wire
from shared.tensors import Tensor

RECORDINGS = Path(__file__).resolve().parent / "recordings"
MODES = ("reoi", "direct")


@dataclass
class Hop:
    service: str
    path: str
    status: int
    request: dict
    response: dict

    @property
    def op(self) -> str:
        return self.path.rsplit("/", 1)[-1]


def json_body(request: httpx.Request, content: bytes) -> dict:
    """A request body as JSON, whichever encoding it came in (a binary one's tensors become base64)."""
    if wire.is_binary(request.headers.get("content-type")):
        return _plain(wire.decode(content))
    return json.loads(content)


def _plain(node):
    if isinstance(node, Tensor):
        return node.model_dump()
    if isinstance(node, dict):
        return {k: _plain(v) for k, v in node.items()}
    return [_plain(v) for v in node] if isinstance(node, list) else node


def signature(body: dict) -> dict:
    """The shapes of a body's top-level tensors (what tells two calls of one path apart)."""
    return {k: v["shape"] for k, v in body.items() if isinstance(v, dict) and "shape" in v and "data" in v}


class RecordingTransport(httpx.AsyncBaseTransport):
    """Passes requests to `inner` (e.g. an ASGITransport of the real service) and keeps each hop."""

    def __init__(self, service: str, inner: httpx.AsyncBaseTransport, hops: list[Hop]):
        self.service, self.inner, self.hops = service, inner, hops

    async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
        if request.method != "POST":         # GET /v1/info, /readyz: passed through, not a hop of the recording
            return await self.inner.handle_async_request(request)
        body = await request.aread()
        slot = len(self.hops)
        self.hops.append(None)  # type: ignore[arg-type] - keeps the order calls started in
        response = await self.inner.handle_async_request(request)
        content = await response.aread()
        answer = json_body(response, content) if wire.is_binary(response.headers.get("content-type")) else json.loads(content)
        self.hops[slot] = Hop(self.service, request.url.path, response.status_code, json_body(request, body), answer)
        return httpx.Response(response.status_code, headers=response.headers, content=content)


def _write(path: Path, value: dict) -> None:
    path.write_bytes(gzip.compress(json.dumps(value, separators=(",", ":")).encode(), compresslevel=9, mtime=0))


def _read(path: Path) -> dict:
    return json.loads(gzip.decompress(path.read_bytes()))


def save(mode: str, select: dict, hops: list[Hop], root: Path = RECORDINGS) -> None:
    folder = root / mode
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("*.json.gz"):
        old.unlink()
    _write(folder / "select.json.gz", select)
    for n, hop in enumerate(hops, 1):
        _write(folder / f"{n:02d}_{hop.service}_{hop.op}.json.gz", asdict(hop))


def load_hops(mode: str, root: Path = RECORDINGS) -> list[Hop]:
    return [Hop(**_read(p)) for p in sorted((root / mode).glob("[0-9]*_*.json.gz"))]


def load_select(mode: str, root: Path = RECORDINGS) -> dict:
    return _read(root / mode / "select.json.gz")


def save_infos(infos: dict[str, dict], root: Path = RECORDINGS) -> None:
    """Each stage's GET /v1/info as recorded (the gateway reads them before its first request)."""
    (root / "infos.json").write_text(json.dumps(infos, indent=1, sort_keys=True) + "\n")


def load_infos(root: Path = RECORDINGS) -> dict[str, dict]:
    path = root / "infos.json"
    return json.loads(path.read_text()) if path.exists() else {}


Fault = Callable[[httpx.Request], httpx.Response]


def fault(kind: str) -> Fault:
    """'500' -> a 500 answer; 'timeout' -> httpx.ReadTimeout; 'garbage' -> 200 with a non-contract body."""
    def answer(request: httpx.Request) -> httpx.Response:
        if kind == "500":
            return httpx.Response(500, json={"error": "internal error"})
        if kind == "timeout":
            raise httpx.ReadTimeout("replayed timeout", request=request)
        if kind == "garbage":
            return httpx.Response(200, content=b'{"frames": "not a tensor", "garbage": true}')
        raise ValueError(kind)
    return answer


def replay_transports(hops: list[Hop], faults: dict[tuple[str, str], Fault] | None = None,
                      infos: dict[str, dict] | None = None) -> dict[str, httpx.MockTransport]:
    """One MockTransport per service answering from `hops` (404 for a call nobody recorded), and GET /v1/info from
    `infos` (default: the recorded ones)."""
    faults = faults or {}
    infos = load_infos() if infos is None else infos

    def handler_for(service: str) -> Callable[[httpx.Request], httpx.Response]:
        def handle(request: httpx.Request) -> httpx.Response:
            if (service, request.url.path) in faults:
                return faults[(service, request.url.path)](request)
            if request.method == "GET" and request.url.path == "/v1/info" and service in infos:
                return httpx.Response(200, json=infos[service])
            if request.method == "GET":
                return httpx.Response(200, json={"service": service, "ready": True, "backend": "replay"})
            body = json_body(request, request.content)
            for hop in hops:
                if hop.service == service and hop.path == request.url.path and signature(hop.request) == signature(body):
                    return httpx.Response(hop.status, json=hop.response)
            return httpx.Response(404, json={"error": f"no recorded {service} {request.url.path} for {signature(body)}"})
        return handle

    return {service: httpx.MockTransport(handler_for(service)) for service in {h.service for h in hops} | {"world_model",
            "segmentation", "inpainting", "depth", "verifier"}}
