"""schemathesis against the gateway's and every stage service's OpenAPI: no input gives a 5xx.

Each app runs in process (ASGI): the gateway over FakeStages, each service with its real embedded
default backend (the shipped checkpoints). schemathesis generates every operation's requests from the
app's /openapi.json, bodies that fit the schema and bodies that break it; `bodies.reshape` rewrites most
bodies' tensors and images so that they decode and reach the service's own checks and backend.
Examples per operation are bounded and derandomized (the same run in CI every time);
REOI_SCHEMATHESIS_EXAMPLES raises the bound for a longer hunt.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterator

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, Phase, given, settings, strategies as st  # noqa: E402  (comes with schemathesis)
from schemathesis.generation.modes import GenerationMode  # noqa: E402

from shared import contracts  # noqa: E402
from shared.settings import Settings  # noqa: E402
from tests.auth_fixtures import ROBOT_HEADERS, SERVICE_HEADERS  # noqa: E402
from tests.openapi.bodies import reshape  # noqa: E402

EXAMPLES = int(os.environ.get("REOI_SCHEMATHESIS_EXAMPLES", "25"))
REQUEST_MODELS = {
    "/v1/select": contracts.SelectRequest, "/v1/reimagine": contracts.ReimagineRequest,
    "/v1/rollout": contracts.RolloutRequest, "/v1/segment": contracts.SegmentRequest,
    "/v1/inpaint": contracts.InpaintRequest, "/v1/depth": contracts.DepthRequest,
    "/v1/distractors": contracts.DistractorRequest, "/v1/verify": contracts.VerifyRequest,
}


def credentials(name: str, tmp_path) -> tuple[dict, dict[str, str]]:
    """The one place for credentials: (Settings fields, headers every generated request and the schema's
    own fetch carry) that let schemathesis in at app `name`: the session's robot key at the gateway, its
    service token at a stage (tests/auth_fixtures.py; the keys files are already in the environment)."""
    return {}, ROBOT_HEADERS if name == "gateway" else SERVICE_HEADERS


def _gateway(tmp_path, **fields):
    from gateway.app import create_app
    from tests.gateway.fakes import FakeStages

    return create_app(Settings(record_dir=tmp_path / "records", **fields), stages=FakeStages())


def _service(name: str) -> Callable:
    def build(tmp_path, **fields):
        settings_ = Settings(**fields)
        app = importlib.import_module(f"services.{name}.app").create_app(settings_)
        app.state.backend = importlib.import_module(f"services.{name}.backends").load_backend(settings_)
        return app

    return build


APPS = {"gateway": _gateway, **{name: _service(name) for name in (
    "world_model", "segmentation", "inpainting", "depth", "verifier")}}


@pytest.fixture(params=list(APPS))
def api(request, tmp_path) -> Iterator[tuple[str, object, dict[str, str]]]:
    from schemathesis.python import asgi

    fields, headers = credentials(request.param, tmp_path)
    yield request.param, APPS[request.param](tmp_path, **fields), headers
    asgi.shutdown_lifespans()  # schemathesis keeps each app's lifespan running until told


def _short(body) -> str:
    """The body with every tensor's data left out (they can be megabytes)."""
    if isinstance(body, dict):
        return "{" + ", ".join(f"{k}: {'...' if k == 'data' else _short(v)}" for k, v in body.items()) + "}"
    if isinstance(body, list):
        return "[" + ", ".join(_short(v) for v in body[:4]) + (", ...]" if len(body) > 4 else "]")
    return repr(body)[:80]


def server_errors(app, examples: int, headers: dict[str, str] | None = None) -> tuple[list[str], dict[str, int]]:
    """Run every operation of `app`'s schema: -> (a line per 5xx answer, operation -> requests sent)."""
    schema = schemathesis.openapi.from_asgi("/openapi.json", app, headers=headers or {})
    failures: list[str] = []
    sent: dict[str, int] = {}
    for result in schema.get_all_operations():
        operation = result.ok()
        sent[operation.label] = 0

        strategy = operation.as_strategy()
        if operation.path in REQUEST_MODELS:  # bodies that break the schema too (wrong types, missing fields)
            strategy = st.one_of(strategy, operation.as_strategy(GenerationMode.NEGATIVE))

        @given(case=strategy, data=st.data())
        @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                  phases=[Phase.explicit, Phase.generate], suppress_health_check=list(HealthCheck))
        def check(case, data) -> None:
            if operation.path in REQUEST_MODELS:
                case.body = reshape(data.draw, case.body, REQUEST_MODELS[operation.path], {})
            case.headers = {**(case.headers or {}), **(headers or {})}  # ours over a generated Authorization
            sent[operation.label] += 1
            try:  # in process, an exception that escapes the app is what a server answers with 500
                status, text = (response := case.call()).status_code, response.text
            except Exception as exc:  # noqa: BLE001
                status, text = 500, f"{type(exc).__name__}: {exc}"
            if status >= 500:
                failures.append(f"{operation.label} -> {status}: {text[:300]}\n    body: {_short(case.body)}")

        check()
    return failures, sent


@pytest.mark.slow
def test_no_operation_answers_5xx(api):
    name, app, headers = api
    failures, sent = server_errors(app, EXAMPLES, headers)
    assert len(sent) >= 4 and all(sent.values()), f"{name}: operations not exercised: {sent}"
    assert not failures, f"{name}: {len(failures)} 5xx answers:\n" + "\n".join(failures[:8])


def test_a_server_error_is_caught():
    """The harness itself: an app with a 500 and an escaping exception gets both reported."""
    from fastapi import Body, FastAPI
    from fastapi.responses import JSONResponse

    app = FastAPI()

    @app.post("/v1/boom", response_model=None)
    def boom(x: int = Body(embed=True)):
        return {"ratio": 1 / (x - x)}

    @app.get("/v1/five", response_model=None)
    def five():
        return JSONResponse({"error": "down"}, status_code=503)

    failures, sent = server_errors(app, 3)
    assert set(sent) == {"POST /v1/boom", "GET /v1/five"} and all(sent.values())
    assert any("ZeroDivisionError" in f for f in failures) and any("-> 503" in f for f in failures)
