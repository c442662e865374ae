"""Consumer side: the gateway against replayed stage answers (httpx.MockTransport), no models run."""

from __future__ import annotations

import base64
import json

import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from gateway.stages import HttpStages
from shared.contracts import SelectResponse
from shared.settings import Settings
from shared.tensors import encode_png
from tests.auth_fixtures import ROBOT_HEADERS
from tests.contracts.hops import MODES, RECORDINGS, fault, load_hops, load_select, replay_transports

REOI_KEYS = {"rollout_safety", "segment_obs", "depth_obs", "distractors", "rollout_plans", "segment_frames",
             "depth_frames", "verify", "total"}
DIRECT_KEYS = {"rollout_plans", "segment_frames", "depth_frames", "verify", "total"}


def _gateway(tmp_path, mode: str, faults=None) -> TestClient:
    settings = Settings(record_dir=tmp_path, stage_timeout_s=5.0)
    stages = HttpStages(settings, transports=replay_transports(load_hops(mode), faults))
    return TestClient(create_app(settings, stages=stages), headers=ROBOT_HEADERS)


def _post(tmp_path, mode: str, body: dict | None = None, faults=None):
    """As a deployed gateway: probed first (it reads the stages' recorded GET /v1/info), then asked."""
    with _gateway(tmp_path, mode, faults) as client:
        client.get("/readyz")
        return client.post("/v1/select", json=body or load_select(mode)["request"])


def _manifest() -> dict:
    return json.loads((RECORDINGS / "manifest.json").read_text())


@pytest.mark.parametrize("mode", MODES)
def test_replay_gives_the_recorded_decision(tmp_path, mode):
    recorded = SelectResponse.model_validate(load_select(mode)["response"]).model_dump()  # + reason codes
    response = _post(tmp_path, mode)
    assert response.status_code == 200, response.text
    answer = SelectResponse.model_validate(response.json()).model_dump()
    assert set(response.json()) == {"decision", "selected", "reason_code", "plans", "distractors", "timings_ms",
                                    "request_id", "decision_id"}
    assert answer["reason_code"] == "verified"
    for key in ("decision", "selected", "plans", "distractors"):
        assert answer[key] == recorded[key], key
    assert set(answer["timings_ms"]) == set(recorded["timings_ms"])
    assert answer["timings_ms"].keys() >= (REOI_KEYS if mode == "reoi" else DIRECT_KEYS)


def test_reoi_recording_reports_distractors_and_direct_does_not():
    reoi, direct = load_select("reoi")["response"], load_select("direct")["response"]
    assert reoi["distractors"] == [] or {"inpaint", "composite"} <= set(reoi["timings_ms"])
    assert _manifest()["scene_distractors"], "the recorded scene has novel distractors"
    assert direct["distractors"] == []
    for d in reoi["distractors"]:
        assert len(d["bbox"]) == 4 and d["mask_id"] >= 1


def _fault_cases():
    if not (RECORDINGS / "manifest.json").exists():
        return []
    paths = sorted({(h.service, h.path) for h in load_hops("reoi")})
    return [(s, p, kind) for s, p in paths for kind in ("500", "timeout", "garbage")]


@pytest.mark.parametrize("service, path, kind", _fault_cases())
def test_a_failing_stage_escalates(tmp_path, service, path, kind):
    response = _post(tmp_path, "reoi", faults={(service, path): fault(kind)})
    assert response.status_code == 200
    answer = response.json()
    assert answer["decision"] == "escalate" and answer["selected"] is None
    assert all(p["status"] == "unsafe" and p["reason"] == f"stage {service} failed" for p in answer["plans"])
    assert answer["reason_code"] == "stage_failed"
    assert len(answer["plans"]) == len(load_select("reoi")["request"]["plans"])


def test_a_stage_answer_of_the_wrong_shape_escalates(tmp_path):
    hops = load_hops("reoi")
    for hop in hops:
        if hop.path == "/v1/rollout":
            frames = hop.response["frames"]
            frames["shape"] = [frames["shape"][0] + 1, *frames["shape"][1:]]  # claims one plan too many
    settings = Settings(record_dir=tmp_path)
    with TestClient(create_app(settings, stages=HttpStages(settings, replay_transports(hops))), headers=ROBOT_HEADERS) as client:
        answer = client.post("/v1/select", json=load_select("reoi")["request"]).json()
    assert answer["decision"] == "escalate" and answer["plans"][0]["reason"].startswith("stage world_model failed")


@pytest.mark.parametrize("change, field", [
    ({"observation": base64.b64encode(b"not an image").decode()}, "observation"),
    ({"plans": [[[0.0, 0.1]]]}, "plans.0.0"),          # 2-D actions: the kitchen spec's are 4-D
    ({"plans": [[[0.0, 0.1, 0.9, 0.0]]]}, "plans.0.0.2"),  # z above the spec's 0.5 m
    ({"plans": []}, "plans"),
    ({"mode": "trust_me"}, "mode"),
])
def test_bad_robot_input_is_4xx(tmp_path, change, field):
    body = {**load_select("reoi")["request"], **change}
    response = _post(tmp_path, "reoi", body=body)
    assert response.status_code == 422 and response.json()["detail"][0]["field"].startswith(field)


def test_nan_action_is_4xx(tmp_path):
    body = load_select("reoi")["request"]
    body["plans"][0][0][0] = float("nan")
    with _gateway(tmp_path, "reoi") as client:
        response = client.post("/v1/select", content=json.dumps(body), headers={"content-type": "application/json"})
    assert response.status_code == 422 and response.json()["detail"][0]["field"].startswith("plans")
