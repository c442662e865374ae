"""Authentication at the gateway (robot keys) and at a stage (the service token), on by default."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest
from fastapi.testclient import TestClient

import shared.auth
from gateway.app import create_app as create_gateway
from gateway.stages import HttpStages
from services.inpainting.app import create_app as create_inpainting
from shared.auth import add_key
from shared.client import ServiceClient
from shared.contracts import Readiness
from shared.settings import Settings
from tests.auth_fixtures import ROBOT_HEADERS, ROBOT_KEY, ROBOT_NAME, SERVICE_HEADERS, SERVICE_TOKEN
from tests.gateway.fakes import FakeStages, observation_png
from tests.services.test_inpainting_service import FakeInpainting, _body as inpaint_body

SELECT = {"observation": observation_png(), "plans": [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2}
OPS = ("/docs", "/openapi.json", "/metrics")


@pytest.fixture
def gateway(tmp_path):
    with TestClient(create_gateway(Settings(record_dir=tmp_path / "records"), stages=FakeStages())) as client:
        yield client


@pytest.fixture
def stage():
    app = create_inpainting(Settings())
    app.state.backend = FakeInpainting()
    with TestClient(app) as client:
        yield client


def _is_401(response, message: str | None = None) -> bool:
    body = response.json()
    assert response.status_code == 401, response.text
    assert response.headers["www-authenticate"].startswith("Bearer")
    assert body["error"] == "unauthorized" and body["detail"][0]["field"] == "authorization"
    assert body["request_id"] == response.headers["x-request-id"]
    return message is None or message in body["detail"][0]["message"]


@pytest.mark.parametrize("headers", [{}, {"Authorization": "Bearer nope"}, {"Authorization": f"Basic {ROBOT_KEY}"},
                                     {"Authorization": ROBOT_KEY}, SERVICE_HEADERS])
def test_gateway_v1_needs_a_robot_key(gateway, headers):
    assert _is_401(gateway.post("/v1/select", json=SELECT, headers=headers))
    assert _is_401(gateway.get("/v1/stages", headers=headers))


def test_gateway_answers_a_robot_key_and_records_its_name(gateway, tmp_path):
    response = gateway.post("/v1/select", json=SELECT, headers=ROBOT_HEADERS)
    assert response.status_code == 200 and response.json()["decision"] == "execute"
    (record,) = [json.loads(line) for line in next((tmp_path / "records").glob("*.jsonl")).read_text().splitlines()]
    assert record["client"] == ROBOT_NAME
    assert ROBOT_KEY not in (tmp_path / "records").joinpath(next((tmp_path / "records").glob("*.jsonl")).name).read_text()


def test_probes_stay_open_and_ops_endpoints_need_credentials(gateway, stage):
    for client in (gateway, stage):
        assert client.get("/healthz").status_code == 200 and client.get("/readyz").status_code == 200
        for path in OPS:
            assert _is_401(client.get(path))
    for path in OPS:
        assert stage.get(path, headers=SERVICE_HEADERS).status_code == 200
        assert gateway.get(path, headers=ROBOT_HEADERS).status_code == 200
        assert gateway.get(path, headers=SERVICE_HEADERS).status_code == 200   # a scraper holding the token


def test_open_ops_endpoints_setting(tmp_path):
    app = create_inpainting(Settings(open_ops_endpoints=True))
    app.state.backend = FakeInpainting()
    with TestClient(app) as client:
        assert all(client.get(path).status_code == 200 for path in OPS)
        assert _is_401(client.post("/v1/inpaint", json=inpaint_body(1)))


def test_stage_needs_the_service_token_and_refuses_a_robot_key(stage):
    assert _is_401(stage.post("/v1/inpaint", json=inpaint_body(1)), "missing")
    assert _is_401(stage.post("/v1/inpaint", json=inpaint_body(1), headers=ROBOT_HEADERS), "invalid")
    assert stage.post("/v1/inpaint", json=inpaint_body(1), headers=SERVICE_HEADERS).status_code == 200


def test_401s_are_counted_in_metrics(stage):
    stage.post("/v1/inpaint", json=inpaint_body(1))
    metrics = stage.get("/metrics", headers=SERVICE_HEADERS).text
    assert 'status="401"' in metrics


def test_comparison_is_constant_time(gateway, stage, monkeypatch):
    calls = []
    real = shared.auth.hmac.compare_digest
    monkeypatch.setattr(shared.auth.hmac, "compare_digest", lambda a, b: (calls.append((a, b)), real(a, b))[1])
    assert gateway.post("/v1/select", json=SELECT, headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert calls, "the robot key was compared with hmac.compare_digest"
    calls.clear()
    assert stage.post("/v1/inpaint", json=inpaint_body(1), headers=SERVICE_HEADERS).status_code == 200
    assert calls and all(len(a) == len(b) == 64 for a, b in calls), "digests, so lengths leak nothing"


def test_a_new_key_works_without_a_restart(tmp_path):
    keys = tmp_path / "keys"
    settings = Settings(record_dir=tmp_path / "records", api_keys_file=keys)
    key_a = add_key(keys, "robot-a")
    with TestClient(create_gateway(settings, stages=FakeStages())) as client:
        assert client.get("/v1/stages", headers={"Authorization": f"Bearer {key_a}"}).status_code == 200
        key_b = add_key(keys, "robot-b")
        assert client.get("/v1/stages", headers={"Authorization": f"Bearer {key_b}"}).status_code == 200
        assert _is_401(client.get("/v1/stages", headers=ROBOT_HEADERS))   # the session's key is not in this file


def test_missing_credentials_fail_closed_and_readyz_says_why(tmp_path):
    app = create_inpainting(Settings(service_token_file=tmp_path / "absent"))
    app.state.backend = FakeInpainting()
    with TestClient(app) as client:
        assert _is_401(client.post("/v1/inpaint", json=inpaint_body(1), headers=SERVICE_HEADERS))
        ready = client.get("/readyz")
        assert ready.status_code == 503 and "reoi keys init" in ready.json()["error"]
    with pytest.raises(shared.auth.CredentialError):   # a gateway without the token cannot load its stages
        HttpStages(Settings(service_token_file=tmp_path / "absent"))


def test_client_name_is_on_request_state(tmp_path):
    app = create_gateway(Settings(record_dir=tmp_path), stages=FakeStages())
    seen = []

    @app.get("/v1/whoami")
    def whoami(request: __import__("fastapi").Request) -> dict:
        seen.append(request.state.client_name)
        return {}

    with TestClient(app, headers=ROBOT_HEADERS) as client:
        client.get("/v1/whoami")
    assert seen == [ROBOT_NAME]


def test_service_client_and_http_stages_send_the_service_token():
    asyncio.run(_send_the_token())


async def _send_the_token():
    seen = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers.get("authorization"))
        return httpx.Response(200, json=Readiness(service="depth", ready=True).model_dump())

    client = ServiceClient("depth", "http://depth", 5.0, httpx.MockTransport(handler), token=SERVICE_TOKEN)
    await client.get_json("/readyz")
    await client.aclose()
    stages = HttpStages(Settings(), transports={s: httpx.MockTransport(handler) for s in
                                                ("world_model", "segmentation", "inpainting", "depth", "verifier")})
    await stages.readiness()
    await stages.aclose()
    assert seen == [f"Bearer {SERVICE_TOKEN}"] * 6


def test_openapi_documents_the_bearer_scheme_on_routes_not_probes(stage):
    spec = stage.get("/openapi.json", headers=SERVICE_HEADERS).json()
    assert spec["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"
    assert spec["paths"]["/v1/inpaint"]["post"]["security"] == [{"HTTPBearer": []}]
    assert "401" in spec["paths"]["/v1/inpaint"]["post"]["responses"]
    assert "security" not in spec["paths"]["/readyz"]["get"]


def test_the_bench_client_sends_the_robot_key_to_the_gateway_and_the_token_to_stages():
    from sim.bench.client import HttpSystem

    seen = {}

    def handler(request: httpx.Request) -> httpx.Response:
        seen[request.url.host] = request.headers.get("authorization")
        return httpx.Response(500)

    async def run() -> None:
        system = HttpSystem("http://gateway", "http://world-model", "http://verifier", api_key=ROBOT_KEY,
                            service_token=SERVICE_TOKEN)
        await system.http.aclose()
        system.http = httpx.AsyncClient(transport=httpx.MockTransport(handler))
        for call in (system.select({}), system._post("world_model", "/v1/rollout", {})):
            with pytest.raises(RuntimeError):
                await call
        await system.aclose()

    asyncio.run(run())
    assert seen == {"gateway": f"Bearer {ROBOT_KEY}", "world-model": f"Bearer {SERVICE_TOKEN}"}


def test_presented_keys_are_never_logged(gateway, caplog):
    caplog.set_level("DEBUG")
    wrong = "reoi_this-is-a-wrong-key-that-must-not-be-logged"
    gateway.post("/v1/select", json=SELECT, headers={"Authorization": f"Bearer {wrong}"})
    gateway.post("/v1/select", json=SELECT, headers=ROBOT_HEADERS)
    assert "401" in caplog.text and wrong not in caplog.text and ROBOT_KEY not in caplog.text
