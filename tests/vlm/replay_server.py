"""A stand-in OpenAI-compatible server for the VLM backend's tests: replays recorded chat completions.

Run as its own process (tests/vlm/conftest.py starts it on a free loopback port):
    python -m uvicorn tests.vlm.replay_server:create_app --factory --port PORT

Recordings are `tests/vlm/recordings/<name>.json`, each an envelope around what a server answered:
    {"description": "...",            what the recording shows
     "status": 200,                   HTTP status to answer (default 200)
     "headers": {"Retry-After": "1"}, response headers (default none)
     "delay_s": 0.0,                  wait this long before answering (default 0)
     "body": {...}}                   the answer: an OpenAI `chat.completion` object, or an error body
Recorded requests never kept their `authorization` header; only bodies and status are replayed.

Control endpoints (under /_replay, not part of the OpenAI API):
    POST /_replay/queue {"names": [...]}  answer the next chat completions with these recordings, in order
    GET  /_replay/requests                every chat-completion request received since the last reset:
                                          {"body": ..., "headers": {...}} (lower-case header names)
    POST /_replay/reset                   empty the queue and the request log
    GET  /_replay/health                  {"ok": true} once the server is up
A chat completion with nothing queued answers 500 naming the problem, so a test that forgot to queue
a recording fails loudly.
"""

from __future__ import annotations

import asyncio
import json
import os
from collections import deque
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel

RECORDINGS = Path(os.environ.get("REPLAY_RECORDINGS", Path(__file__).parent / "recordings"))


class Queue(BaseModel):
    names: list[str]


def load_recording(name: str) -> dict:
    envelope = json.loads((RECORDINGS / f"{name}.json").read_text())
    if "body" not in envelope:
        raise ValueError(f"recording {name} has no body")
    return envelope


def create_app() -> FastAPI:
    app = FastAPI(title="OpenAI-compatible replay server (tests)")
    queue: deque[dict] = deque()
    received: list[dict] = []

    @app.get("/_replay/health")
    def read_health() -> dict:
        return {"ok": True}

    @app.post("/_replay/queue")
    def queue_recordings(request: Queue) -> dict:
        queue.extend(load_recording(name) for name in request.names)
        return {"queued": len(queue)}

    @app.get("/_replay/requests")
    def read_requests() -> list[dict]:
        return received

    @app.post("/_replay/reset")
    def reset() -> dict:
        queue.clear()
        received.clear()
        return {"ok": True}

    @app.post("/v1/chat/completions")
    async def create_chat_completion(request: Request) -> JSONResponse:
        received.append({"body": await request.json(), "headers": dict(request.headers)})
        if not queue:
            return JSONResponse(status_code=500, content={"error": {"message": "replay: no recording queued"}})
        envelope = queue.popleft()
        if envelope.get("delay_s"):
            await asyncio.sleep(envelope["delay_s"])
        return JSONResponse(status_code=envelope.get("status", 200), content=envelope["body"],
                            headers=envelope.get("headers", {}))

    return app
