"""A fake stage process for the fault suite: every stage endpoint, answered by tests.gateway.fakes.FakeStages
(no models), with a switchable misbehaviour. Run one per stage:

    python -m uvicorn --factory tests.faults.fake_stage:create_app --port 9104

POST /fake/mode {"mode": ..., "delay_s": ..., "depth_m": ...} switches what it does:
  ok       answer as FakeStages does;
  slow     wait `delay_s` first (asynchronously: /fake/* still answer);
  garbage  200 with a body no contract accepts;
  depth    answer, with every depth value set to `depth_m` (finite but implausible: -5, 1e30).
GET /fake/calls counts the stage calls per path (on arrival), so a test can tell a call never came.
"""

from __future__ import annotations

import asyncio
import collections

import numpy as np
from fastapi import FastAPI, Request, Response

from shared.contracts import ServiceInfo
from shared.spec import load_spec
from shared.tensors import encode_array
from tests.gateway.fakes import FakeStages, read_body, stage_routes


def create_app() -> FastAPI:
    routes = stage_routes(FakeStages())
    state = {"mode": "ok", "delay_s": 0.0, "depth_m": 1.0}
    calls: collections.Counter = collections.Counter()
    app = FastAPI(title="reoi fake stage")

    @app.get("/healthz")
    def read_health() -> dict:
        return {"service": "fake", "alive": True}

    @app.get("/readyz")
    def read_ready() -> dict:
        return {"service": "fake", "ready": True, "backend": "fake"}

    @app.get("/v1/info")
    def read_info() -> dict:   # the kitchen spec, as every real stage would report it
        return ServiceInfo(service="fake", ready=True, backend="fake", inputs=[], outputs=[],
                           spec=load_spec("kitchen").info()).model_dump()

    @app.post("/fake/mode")
    def set_mode(body: dict) -> dict:
        state.update(body)
        return state

    @app.get("/fake/calls")
    def read_calls() -> dict:
        return dict(calls)

    def route(path: str, model, method):
        async def handle(request: Request) -> Response:
            calls[path] += 1
            if state["mode"] == "slow":
                await asyncio.sleep(float(state["delay_s"]))
            if state["mode"] == "garbage":
                return Response(b'{"frames": {"dtype": "uint8", "shape": [1], "data": "!!"}, "oops"', media_type="application/json")
            answer = await method(read_body(model, await request.body(), request.headers.get("content-type")))
            if state["mode"] == "depth" and path == "/v1/depth":
                depth = np.full(answer.depth.shape, float(state["depth_m"]), np.float32)
                answer = answer.model_copy(update={"depth": encode_array(depth)})
            return Response(answer.model_dump_json(), media_type="application/json")

        app.add_api_route(path, handle, methods=["POST"])

    for path, (model, method) in routes.items():
        route(path, model, method)
    return app
