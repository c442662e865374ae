"""The gateway's HTTP layer with FakeStages: robot input errors are 4xx naming the field."""

import base64
import json

import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from shared.settings import Settings
from tests.gateway.fakes import FakeStages, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2


@pytest.fixture
def client(tmp_path):
    app = create_app(Settings(record_dir=tmp_path / "records", max_body_mb=1.0), stages=FakeStages())
    with TestClient(app) as c:
        yield c


def _body(**fields):
    return {"observation": observation_png(), "plans": PLANS, **fields}


def test_select_answers_and_records(client, tmp_path):
    response = client.post("/v1/select", json=_body())
    assert response.status_code == 200, response.text
    answer = response.json()
    assert set(answer) == {"decision", "selected", "plans", "distractors", "timings_ms", "request_id"}
    assert answer["decision"] == "execute" and answer["request_id"] == response.headers["x-request-id"]
    (path,) = (tmp_path / "records").glob("decisions-*.jsonl")
    (line,) = path.read_text().splitlines()
    record = json.loads(line)
    assert record["request_id"] == answer["request_id"] and record["decision"] == "execute"
    assert record["plans"] == PLANS and len(record["body_sha256"]) == 64 and record["mode"] == "reoi"


def test_select_escalates_when_a_stage_fails(tmp_path):
    app = create_app(Settings(record_dir=tmp_path), stages=FakeStages(fail="depth"))
    with TestClient(app) as c:
        answer = c.post("/v1/select", json=_body()).json()
    assert answer["decision"] == "escalate" and answer["selected"] is None
    assert answer["plans"][0]["reason"].startswith("stage depth failed")


def _field_of_error(response) -> str:
    """The field an error names (a model-level check names it at the start of its message)."""
    detail = response.json()["detail"][0]
    return detail["field"] if detail["field"] != "body" else detail["message"].split("error, ")[-1]


@pytest.mark.parametrize("fields, field", [
    ({"observation": "not base64!"}, "observation"),
    ({"observation": base64.b64encode(b"no image").decode()}, "observation"),
    ({"plans": []}, "plans"),
    ({"plans": [[[0.0, 0.0, 9.0, 0.0]]]}, "plans.0.0"),
    ({"plans": [[[0.0, 0.0, 0.3]]]}, "plans.0.0"),
    ({"plans": [[[0.0, 0.0, 0.3, 0.0]], [[0.0, 0.0, 0.3, 0.0]] * 2]}, "plans"),
    ({"mode": "dream"}, "mode"),
])
def test_bad_robot_input_is_422_naming_the_field(client, fields, field):
    response = client.post("/v1/select", json=_body(**fields))
    assert response.status_code == 422, response.text
    assert _field_of_error(response).startswith(field)


def test_nan_action_is_422(client):
    body = json.dumps(_body()).replace("0.3", "NaN", 1)
    response = client.post("/v1/select", content=body, headers={"content-type": "application/json"})
    assert response.status_code == 422 and _field_of_error(response).startswith("plans")


def test_oversized_body_is_413(client):
    response = client.post("/v1/select", content=b"{" + b" " * (2 * 2**20) + b"}", headers={"content-type": "application/json"})
    assert response.status_code == 413


def test_reimagine_returns_composited_frames(client):
    response = client.post("/v1/reimagine", json={"observation": observation_png(), "plans": PLANS})
    assert response.status_code == 200, response.text
    answer = response.json()
    assert answer["frames"]["shape"] == [2, 6, 64, 64, 3] and answer["inpainted_observation"]
    assert [d["mask_id"] for d in answer["distractors"]] == [1]


def test_reimagine_stage_failure_is_502(tmp_path):
    with TestClient(create_app(Settings(record_dir=tmp_path), stages=FakeStages(fail="world_model"))) as c:
        response = c.post("/v1/reimagine", json={"observation": observation_png(), "plans": PLANS})
    assert response.status_code == 502 and response.json()["detail"][0]["field"] == "world_model"


def test_stages_lists_readiness(client):
    assert client.get("/v1/stages").json()["verifier"]["ready"] is True
    assert client.get("/readyz").status_code == 200
