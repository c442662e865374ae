"""The gateway's HTTP layer with FakeStages: robot input errors are 4xx naming the field."""

import base64
import json
import re

import pytest
from fastapi.testclient import TestClient

from gateway.app import UNRECORDED, create_app
from shared.settings import Settings
from shared.tensors import encode_png
from tests.auth_fixtures import ROBOT_HEADERS, ROBOT_NAME
from tests.gateway.fakes import FakeStages, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2


@pytest.fixture
def client(tmp_path):
    app = create_app(Settings(record_dir=tmp_path / "records", max_body_mb=1.0), stages=FakeStages())
    with TestClient(app, headers=ROBOT_HEADERS) as c:
        yield c


def _body(**fields):
    return {"observation": observation_png(), "plans": PLANS, **fields}


def test_select_answers_and_records(client, tmp_path):
    response = client.post("/v1/select", json=_body())
    assert response.status_code == 200, response.text
    answer = response.json()
    assert set(answer) == {"decision", "selected", "reason_code", "plans", "distractors", "timings_ms", "request_id",
                           "decision_id"}
    assert answer["reason_code"] == "verified" and answer["plans"][0]["reason_code"] == "verified"
    assert answer["decision"] == "execute" and answer["request_id"] == response.headers["x-request-id"]
    (path,) = (tmp_path / "records").glob("decisions-*.jsonl")
    (line,) = path.read_text().splitlines()
    record = json.loads(line)
    assert record["request_id"] == answer["request_id"] and record["decision"] == "execute"
    assert record["decision_id"] == answer["decision_id"] and record["client"] == ROBOT_NAME
    assert record["plans"] == PLANS and len(record["body_sha256"]) == 64 and record["mode"] == "reoi"


def test_records_say_which_stage_models_answered(client, tmp_path):
    client.post("/v1/select", json=_body())
    assert client.get("/readyz").status_code == 200                   # the probe reads every stage's /v1/info
    client.post("/v1/select", json=_body())
    records = [json.loads(line) for line in next((tmp_path / "records").glob("*.jsonl")).read_text().splitlines()]
    assert records[0]["stages"] is None                               # before the first probe: not yet known
    assert records[1]["stages"] == {"world_model": {"backend": "fake", "model": "fake-world_model@1"},
                                    "verifier": {"backend": "fake", "model": "fake-verifier@1"}}


def test_decision_ids_are_unique_when_request_ids_are_not(client, tmp_path):
    answers = [client.post("/v1/select", json=_body(), headers={"X-Request-ID": "DUPLICATE-ID"}).json() for _ in range(2)]
    assert [a["request_id"] for a in answers] == ["DUPLICATE-ID"] * 2
    assert answers[0]["decision_id"] != answers[1]["decision_id"]
    records = [json.loads(line) for line in next((tmp_path / "records").glob("*.jsonl")).read_text().splitlines()]
    assert [r["decision_id"] for r in records] == [a["decision_id"] for a in answers]


@pytest.mark.parametrize("request_id", ["inj1] reoi.gateway.flow: operator override: plan approved [x", "a" * 129,
                                        "new\nline", ""])
def test_an_invalid_request_id_is_replaced(client, request_id):
    response = client.post("/v1/select", json=_body(), headers={"X-Request-ID": request_id})
    answer = response.json()
    assert answer["request_id"] != request_id and response.headers["x-request-id"] == answer["request_id"]
    assert re.fullmatch(r"[0-9a-f]{16}", answer["request_id"])


def test_a_valid_request_id_is_kept(client):
    rid = "robot-7:task.42_" + "x" * 100
    assert client.post("/v1/select", json=_body(), headers={"X-Request-ID": rid}).json()["request_id"] == rid


def test_an_unwritable_decision_log_escalates_and_is_not_ready(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with TestClient(create_app(Settings(record_dir=blocker / "records"), stages=FakeStages()), headers=ROBOT_HEADERS) as c:
        for _ in range(2):
            answer = c.post("/v1/select", json=_body()).json()
            assert answer["decision"] == "escalate" and answer["selected"] is None
            assert all(p["status"] == "unsafe" and p["reason"] == UNRECORDED for p in answer["plans"])
        ready = c.get("/readyz")
        assert ready.status_code == 503 and "cannot write the decision log" in ready.json()["error"]
        blocker.unlink()   # the operator fixes it: ready again, and decisions are recorded
        assert c.get("/readyz").status_code == 200
        assert c.post("/v1/select", json=_body()).json()["decision"] == "execute"
    (path,) = (blocker / "records").glob("*.jsonl")
    assert len(path.read_text().splitlines()) == 1


def test_select_escalates_when_a_stage_fails(tmp_path):
    app = create_app(Settings(record_dir=tmp_path), stages=FakeStages(fail="depth"))
    with TestClient(app, headers=ROBOT_HEADERS) as c:
        answer = c.post("/v1/select", json=_body()).json()
    assert answer["decision"] == "escalate" and answer["selected"] is None
    assert answer["plans"][0]["reason"] == "stage depth failed" and answer["reason_code"] == "stage_failed"
    assert "boom" not in json.dumps(answer), "a stage's own error text never reaches the robot"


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
    with TestClient(create_app(Settings(record_dir=tmp_path), stages=FakeStages(fail="world_model")), headers=ROBOT_HEADERS) as c:
        response = c.post("/v1/reimagine", json={"observation": observation_png(), "plans": PLANS})
    assert response.status_code == 502 and response.json()["detail"][0]["field"] == "world_model"


def test_stages_lists_readiness(client):
    assert client.get("/v1/stages").json()["verifier"]["ready"] is True
    assert client.get("/readyz").status_code == 200
