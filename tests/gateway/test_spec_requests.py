"""Request validation comes from the spec; every error status answers the same ErrorResponse; the OpenAPI
schema describes every field and shows an example /v1/select body."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from shared.contracts import ErrorResponse
from shared.settings import Settings
from shared.tensors import encode_png
from tests.gateway.fakes import FakeStages, observation_png
from tests.spec.helpers import WIDE, write_spec
from tests.auth_fixtures import ROBOT_HEADERS

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 4] * 2


@pytest.fixture
def client(tmp_path):
    with TestClient(create_app(Settings(record_dir=tmp_path), stages=FakeStages()), headers=ROBOT_HEADERS) as c:
        yield c


def _fields(response) -> list[str]:
    assert response.status_code == 422, response.text
    return [d.field for d in ErrorResponse.model_validate(response.json()).detail]


def test_two_d_plans_sent_to_the_kitchen_gateway_name_every_action(client):
    response = client.post("/v1/select", json={"observation": observation_png(), "plans": [[[0.1, 0.2]] * 4]})
    assert _fields(response) == ["plans.0.0", "plans.0.1", "plans.0.2", "plans.0.3"]
    assert "has 2 values, the spec's action has 4 (x, y, z, gripper)" in response.json()["detail"][0]["message"]


def test_bounds_limits_and_proprio_come_from_the_spec(client):
    body = {"observation": observation_png(), "plans": [[[0.0, 0.0, 0.3, 0.0]] * 3 + [[0.0, 0.0, 0.9, 0.0]]]}
    response = client.post("/v1/select", json=body)
    assert _fields(response) == ["plans.0.3.2"] and "z=0.9 is outside [0, 0.5] m" in response.text
    assert _fields(client.post("/v1/select", json={**body, "plans": PLANS * 17})) == ["plans"]          # K = 34 > 32
    assert _fields(client.post("/v1/select", json={**body, "plans": [PLANS[0] * 9]})) == ["plans.0"]    # T = 36 > 32
    assert _fields(client.post("/v1/select", json={**body, "plans": PLANS, "proprio": [0.0, 0.1]})) == ["proprio"]
    assert _fields(client.post("/v1/select", json={**body, "plans": PLANS, "safety_plan": [[0.0, 0.0, 0.3]]})) == [
        "safety_plan.0"]
    assert _fields(client.post("/v1/reimagine", json={**body, "plans": [[[1.0, 0.0, 0.3, 0.0]]]})) == ["plans.0.0.0"]


def test_a_gateway_on_another_spec_sends_that_spec_s_frames(tmp_path):
    settings = Settings(record_dir=tmp_path, spec=str(write_spec(tmp_path, WIDE)))
    for frame in (np.zeros((48, 64, 3), np.uint8), np.zeros((64, 64, 3), np.uint8)):     # the second is cropped
        stages = FakeStages()
        with TestClient(create_app(settings, stages=stages), headers=ROBOT_HEADERS) as c:
            assert c.post("/v1/select", json={"observation": encode_png(frame), "plans": PLANS}).status_code == 200
        assert stages.requests("world_model")[0].observations.shape == [1, 48, 64, 3]
    with TestClient(create_app(settings.model_copy(update={"max_image_pixels": 1000}), stages=FakeStages()), headers=ROBOT_HEADERS) as c:
        response = c.post("/v1/select", json={"observation": observation_png(), "plans": PLANS})
    assert _fields(response) == ["observation"] and "more than the limit" in response.text


def test_every_error_status_has_the_same_shape(tmp_path):
    app = create_app(Settings(record_dir=tmp_path, max_body_mb=0.01), stages=FakeStages())
    with TestClient(app, headers=ROBOT_HEADERS) as c:
        answers = {
            404: c.get("/v1/nothing"),
            405: c.get("/v1/select"),
            413: c.post("/v1/select", content=b"{" + b" " * 20_000 + b"}", headers={"content-type": "application/json"}),
            422: c.post("/v1/select", json={"plans": PLANS}),
        }
        app.state.backend = None                       # as while the stages load: 503
        answers[503] = c.post("/v1/select", json={"observation": observation_png(), "plans": PLANS})
    for status, response in answers.items():
        assert response.status_code == status, (status, response.text)
        body = ErrorResponse.model_validate(response.json())
        assert body.error and body.detail and body.request_id == response.headers["x-request-id"]
    assert answers[404].json()["detail"][0]["field"] == "path"


def test_openapi_describes_every_field_and_shows_an_example():
    schema = create_app(Settings()).openapi()
    missing = [f"{name}.{prop}" for name, component in schema["components"]["schemas"].items()
               for prop, value in component.get("properties", {}).items() if "description" not in value]
    assert missing == []
    select = schema["paths"]["/v1/select"]["post"]
    examples = select["requestBody"]["content"]["application/json"]["examples"]
    assert examples["kitchen"]["value"]["plans"][0][0] == [0.0, 0.1, 0.3, 0.0]
    for status in ("413", "422", "503"):
        assert select["responses"][status]["content"]["application/json"]["schema"]["$ref"].endswith("/ErrorResponse")
    assert "metres" in schema["components"]["schemas"]["SelectRequest"]["properties"]["plans"]["description"]
