"""GET /v1/info on every process, and the gateway not ready while a stage's spec disagrees with its own."""

from __future__ import annotations

import httpx
import pytest
from fastapi.testclient import TestClient

from gateway.agreement import RECHECK_S
from gateway.app import create_app as create_gateway
from gateway.stages import STAGE_SERVICES, HttpStages
from shared.contracts import ServiceInfo
from shared.settings import Settings
from shared.spec import load_spec
from tests.gateway.fakes import FakeStages
from tests.spec.helpers import PLANAR, WIDE, write_spec
from tests.auth_fixtures import ROBOT_HEADERS, SERVICE_HEADERS


class FakeBackend:
    name = "fake"
    model = "fake-model@12"


def _apps():
    from services.depth.app import create_app as depth
    from services.inpainting.app import create_app as inpainting
    from services.segmentation.app import create_app as segmentation
    from services.verifier.app import create_app as verifier
    from services.world_model.app import create_app as world_model

    return {"world_model": world_model, "segmentation": segmentation, "inpainting": inpainting, "depth": depth,
            "verifier": verifier}


@pytest.mark.parametrize("service", STAGE_SERVICES)
def test_every_stage_serves_info_for_its_spec(service, tmp_path):
    app = _apps()[service](Settings(spec=str(write_spec(tmp_path, WIDE))))
    app.state.backend = FakeBackend()
    with TestClient(app, headers=SERVICE_HEADERS) as client:
        info = ServiceInfo.model_validate(client.get("/v1/info").json())
    assert info.service == service and info.ready and info.backend == "fake"
    assert (info.model_name, info.model_version) == ("fake-model", "12")
    assert info.spec.name == "wide" and (info.spec.image.height, info.spec.image.width) == (48, 64)
    assert info.spec.action.dim == 4 and info.spec.action.low == [-0.6, -0.4, 0.0, 0.0]
    assert info.spec.plans.max_plans == 32 and info.spec.plans.max_steps == 32
    images = next(t for t in info.inputs if t.name in ("observations", "images", "frames"))
    assert images.datatype == "uint8" and images.shape[-3:] == [48, 64, 3]
    if service == "world_model":
        plans = next(t for t in info.inputs if t.name == "plans")
        assert plans.shape == [-1, -1, 4] and plans.datatype == "float32" and "z [m]" in plans.description


def test_gateway_info_describes_the_robots_request(tmp_path):
    with TestClient(create_gateway(Settings(record_dir=tmp_path), stages=FakeStages()), headers=ROBOT_HEADERS) as client:
        info = client.get("/v1/info").json()
    assert info["service"] == "gateway" and info["spec"]["name"] == "kitchen" and info["ready"] is True
    plans = next(t for t in info["inputs"] if t["name"] == "plans")
    assert plans["shape"] == [-1, -1, 4] and "K <= 32" in plans["description"]
    assert info["stages"] == {"world_model": "agrees", "verifier": "agrees"}


def test_a_stage_with_another_spec_leaves_the_gateway_not_ready(tmp_path):
    stages = FakeStages()
    stages.specs = {"world_model": load_spec(write_spec(tmp_path, PLANAR)).info()}
    with TestClient(create_gateway(Settings(record_dir=tmp_path), stages=stages), headers=ROBOT_HEADERS) as client:
        ready = client.get("/readyz")
        assert ready.status_code == 503 and ready.json()["ready"] is False
        error = ready.json()["error"]
        assert "world_model" in error and "spec 'planar', not 'kitchen'" in error and "action.dim 2, not 4" in error
        assert "verifier" not in error
        assert client.get("/v1/info").json()["stages"]["verifier"] == "agrees"
        stages.specs = {}                                  # the stage restarted with the kitchen spec
        assert client.get("/readyz").status_code == 200    # re-checked while not ready
        stages.specs = {"verifier": load_spec(write_spec(tmp_path, WIDE)).info()}
        assert client.get("/readyz").status_code == 200    # an agreement is kept a while ...
        client.app.state.stages_agreed_at -= RECHECK_S     # ... RECHECK_S later the stages are read again
        assert "verifier: spec 'wide'" in client.get("/readyz").json()["error"]


def _info_transport(answers: dict[str, object]) -> dict[str, httpx.MockTransport]:
    """Per stage, a transport answering GET /v1/info with answers[service] (a spec, a status code or an error)."""
    def make(service: str) -> httpx.MockTransport:
        def handler(request: httpx.Request) -> httpx.Response:
            answer = answers[service]
            if isinstance(answer, Exception):
                raise answer
            if isinstance(answer, int):
                return httpx.Response(answer, json={"error": "not found"})
            body = ServiceInfo(service=service, ready=True, inputs=[], outputs=[], spec=answer)
            return httpx.Response(200, json=body.model_dump())
        return httpx.MockTransport(handler)
    return {service: make(service) for service in STAGE_SERVICES}


def test_gateway_reads_every_stages_info_over_http(tmp_path):
    kitchen = load_spec("kitchen").info()
    answers: dict[str, object] = {s: kitchen for s in STAGE_SERVICES}
    answers["depth"] = load_spec(write_spec(tmp_path, WIDE)).info()
    answers["inpainting"] = 404
    answers["verifier"] = httpx.ConnectError("refused")
    settings = Settings(record_dir=tmp_path)
    stages = HttpStages(settings, transports=_info_transport(answers))
    with TestClient(create_gateway(settings, stages=stages), headers=ROBOT_HEADERS) as client:
        error = client.get("/readyz").json()["error"]
        assert "depth: spec 'wide', not 'kitchen'; image 48x64, not 64x64" in error
        assert "inpainting: GET /v1/info answered 404" in error and "verifier: GET /v1/info failed" in error
        assert "world_model" not in error and "segmentation" not in error
        answers.update(depth=kitchen, inpainting=kitchen, verifier=kitchen)
        assert client.get("/readyz").status_code == 200


@pytest.mark.parametrize("service", ("gateway", *STAGE_SERVICES))
def test_every_field_of_every_openapi_schema_is_described(service):
    create = create_gateway if service == "gateway" else _apps()[service]
    schema = create(Settings()).openapi()
    missing = [f"{name}.{prop}" for name, component in schema["components"]["schemas"].items()
               for prop, value in component.get("properties", {}).items() if "description" not in value]
    assert missing == []
    assert "/v1/info" in schema["paths"]
