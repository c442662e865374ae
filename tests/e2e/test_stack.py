"""End to end over HTTP: the robot's request through six real processes (embedded backends)."""

from __future__ import annotations

import httpx
import pytest

from reoi.demo import make_scene
from shared.contracts import SelectResponse

pytestmark = pytest.mark.e2e


def _select(stack, body: dict) -> httpx.Response:
    return httpx.post(stack.urls["gateway"] + "/v1/select", json=body, timeout=120, trust_env=False)


def test_select_over_http_answers_the_contract(stack):
    scene = make_scene(plans=3, steps=6)
    response = _select(stack, scene.select_body(mode="reoi"))
    assert response.status_code == 200, response.text
    answer = SelectResponse.model_validate_json(response.content)
    assert answer.decision in ("execute", "escalate") and len(answer.plans) == 3
    assert not any(p.reason.startswith("stage ") for p in answer.plans), "every stage answered"
    assert {"rollout_safety", "distractors", "rollout_plans", "verify", "total"} <= set(answer.timings_ms)
    assert answer.decision == "escalate" or answer.plans[answer.selected].status == "safe"
    stages = httpx.get(stack.urls["gateway"] + "/v1/stages", timeout=10, trust_env=False).json()
    assert all(s["ready"] for s in stages.values())
    (record,) = (stack.out_dir / "decisions").glob("decisions-*.jsonl")
    assert answer.request_id in record.read_text()


def test_all_six_serve_info_for_the_same_spec(stack):
    infos = {name: httpx.get(url + "/v1/info", timeout=10, trust_env=False).json() for name, url in stack.urls.items()}
    assert set(infos) == {"gateway", "world_model", "segmentation", "inpainting", "depth", "verifier"}
    for name, info in infos.items():
        assert info["service"] == name and info["ready"] is True, info
        assert info["spec"] == infos["gateway"]["spec"] and info["spec"]["name"] == "kitchen"
    assert set(infos["gateway"]["stages"].values()) == {"agrees"}
    assert infos["world_model"]["model_name"] == "world_model" and infos["world_model"]["model_version"]


def test_the_client_against_the_live_stack(stack):
    from reoi.client import Client, ClientError

    scene = make_scene(plans=3, steps=6)
    with Client(stack.urls["gateway"], timeout=120) as client:
        selection = client.select(observation=scene.observation, plans=scene.plans, proprio=scene.proprio)
        assert selection.decision in ("execute", "escalate") and len(selection.verdicts) == 3
        assert not selection.execute or selection.verdicts[selection.selected].status == "safe"
        with pytest.raises(ClientError, match="plans"):
            client.select(observation=scene.observation, plans=scene.plans[..., :2])


def test_a_killed_stage_makes_the_gateway_escalate(stack):
    depth = stack.services["depth"].process
    depth.terminate()
    depth.wait(timeout=30)
    response = _select(stack, make_scene(plans=2, steps=5).select_body(mode="direct"))
    assert response.status_code == 200
    answer = response.json()
    assert answer["decision"] == "escalate" and answer["selected"] is None
    assert all(p["status"] == "unsafe" and p["reason"].startswith("stage depth failed") for p in answer["plans"])
