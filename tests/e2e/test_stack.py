"""End to end over HTTP: the robot's request through six real processes (embedded backends)."""

from __future__ import annotations

import json
import os
import signal
import time

import httpx
import pytest

from reoi.demo import make_scene
from reoi.stack import STACK_KEY_NAME
from shared.contracts import SelectResponse
from tests.polling import wait_for

pytestmark = pytest.mark.e2e


def _select(stack, body: dict) -> httpx.Response:
    return httpx.post(stack.urls["gateway"] + "/v1/select", json=body, headers=stack.robot_headers, timeout=120,
                      trust_env=False)


def test_select_over_http_answers_the_contract(stack):
    scene = make_scene(plans=3, steps=6)
    response = _select(stack, scene.select_body(mode="reoi"))
    assert response.status_code == 200, response.text
    answer = SelectResponse.model_validate_json(response.content)
    assert answer.decision in ("execute", "escalate") and len(answer.plans) == 3
    assert not any(p.reason.startswith("stage ") for p in answer.plans), "every stage answered"
    assert {"rollout_safety", "distractors", "rollout_plans", "verify", "total"} <= set(answer.timings_ms)
    assert answer.decision == "escalate" or answer.plans[answer.selected].status == "safe"
    stages = httpx.get(stack.urls["gateway"] + "/v1/stages", headers=stack.robot_headers, timeout=10, trust_env=False).json()
    assert all(s["ready"] for s in stages.values())
    (record,) = (stack.out_dir / "decisions").glob("decisions-*.jsonl")
    assert answer.request_id in record.read_text()


def test_requests_without_credentials_get_401_at_the_gateway_and_at_a_stage(stack):
    body = make_scene(plans=2, steps=5).select_body(mode="direct")
    for headers in ({}, stack.service_headers):
        response = httpx.post(stack.urls["gateway"] + "/v1/select", json=body, headers=headers, timeout=30, trust_env=False)
        assert response.status_code == 401 and response.headers["www-authenticate"].startswith("Bearer")
    for headers in ({}, stack.robot_headers):   # the bypass: a verdict straight from the verifier
        response = httpx.post(stack.urls["verifier"] + "/v1/verify", json={}, headers=headers, timeout=30, trust_env=False)
        assert response.status_code == 401


def test_the_decision_log_verifies_and_names_the_client(stack):
    from gateway.audit import verify

    report = verify([stack.out_dir / "decisions"])
    assert report.ok, report.problems
    (path,) = (stack.out_dir / "decisions").glob("decisions-*.jsonl")
    records = [json.loads(line) for line in path.read_text().splitlines()]
    assert all(r["client"] == STACK_KEY_NAME for r in records)
    models = records[-1]["stages"]            # what each stage's /v1/info said at the start-up probes
    assert set(models) == {"world_model", "segmentation", "inpainting", "depth", "verifier"}
    assert models["world_model"]["backend"] == "embedded" and models["world_model"]["precision"] == "float32"
    assert models["world_model"]["model"].startswith("world_model@")


def test_all_six_serve_info_for_the_same_spec(stack):
    def info(name: str, url: str) -> dict:
        headers = stack.robot_headers if name == "gateway" else stack.service_headers
        return httpx.get(url + "/v1/info", headers=headers, timeout=10, trust_env=False).json()

    infos = {name: info(name, url) for name, url in stack.urls.items()}
    assert set(infos) == {"gateway", "world_model", "segmentation", "inpainting", "depth", "verifier"}
    for name, info in infos.items():
        assert info["service"] == name and info["ready"] is True, info
        assert info["spec"] == infos["gateway"]["spec"] and info["spec"]["name"] == "kitchen"
    assert set(infos["gateway"]["stages"].values()) == {"agrees"}
    assert infos["world_model"]["model_name"] == "world_model" and infos["world_model"]["model_version"]


def test_the_client_against_the_live_stack(stack):
    from reoi.client import Client, ClientError

    scene = make_scene(plans=3, steps=6)
    with Client(stack.urls["gateway"], api_key=stack.api_key, timeout=120) as client:
        selection = client.select(observation=scene.observation, plans=scene.plans, proprio=scene.proprio)
        assert selection.decision in ("execute", "escalate") and len(selection.verdicts) == 3
        assert not selection.execute or selection.verdicts[selection.selected].status == "safe"
        with pytest.raises(ClientError, match="plans"):
            client.select(observation=scene.observation, plans=scene.plans[..., :2])


def test_a_stage_killed_with_sigkill_escalates_until_the_supervisor_restarts_it(stack):
    depth = stack.services["depth"]
    others = {name: svc.process.pid for name, svc in stack.services.items() if name != "depth"}
    stack.restart_backoff_s = 3600.0     # hold the restart until the escalation is seen
    stack.start_supervisor()
    old_pid = depth.process.pid
    os.kill(old_pid, signal.SIGKILL)
    wait_for(lambda: depth.restart_at is not None, 30, "the supervisor to notice the exit")
    body = make_scene(plans=2, steps=5).select_body(mode="direct")
    answer = _select(stack, body).json()
    assert answer["decision"] == "escalate" and answer["selected"] is None
    assert all(p["status"] == "unsafe" and p["reason"].startswith("stage depth failed") for p in answer["plans"])
    depth.restart_at = time.monotonic()  # release the held restart
    wait_for(lambda: depth.restarts == 1, 30, "the restart")

    def ready() -> bool:
        try:
            return httpx.get(depth.url + "/readyz", timeout=5, trust_env=False).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(ready, 180, "the restarted depth's /readyz")
    assert depth.process.pid != old_pid
    assert {name: svc.process.pid for name, svc in stack.services.items() if name != "depth"} == others
    answer = _select(stack, body).json()
    assert not any(p["reason"].startswith("stage ") for p in answer["plans"]), "every stage answers again"


def test_pipelined_plans_over_http_answer_as_one_batch_in_process(stack):
    """K=16: two chunks of 8 over HTTP (RolloutRequest.rows on the binary wire), the same verdicts as one batch."""
    import asyncio

    from gateway.flow import ReoiFlow
    from gateway.local import LocalStages
    from shared.contracts import SelectRequest
    from shared.settings import Settings

    body = make_scene(plans=16, steps=2).select_body(mode="reoi")
    response = _select(stack, body)
    assert response.status_code == 200, response.text
    chunked = SelectResponse.model_validate_json(response.content)
    assert "predict" in chunked.timings_ms, "the plans went in chunks"
    settings = Settings(gateway_plan_chunk=0)
    whole = asyncio.run(ReoiFlow(LocalStages(settings), settings).select(SelectRequest(**body)))
    assert "predict" not in whole.timings_ms
    assert (chunked.decision, chunked.selected) == (whole.decision, whole.selected)
    assert [p.model_dump() for p in chunked.plans] == [p.model_dump() for p in whole.plans]
    assert [d.model_dump() for d in chunked.distractors] == [d.model_dump() for d in whole.distractors]
