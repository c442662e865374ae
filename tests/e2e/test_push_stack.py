"""End to end over HTTP with the push spec: six real processes started with REOI_SPEC=push take their
backends, checkpoints and data files from specs/push.yaml alone (its `settings:` section), every /v1/info
reports the push spec, and one /v1/select on a simulated push scene is answered by every stage.
Skipped until push's world-model checkpoint and colour prototypes are in checkpoints/push/."""

from __future__ import annotations

import base64

import cv2
import httpx
import numpy as np
import pytest

from reoi.registry import SERVICES
from reoi.stack import Stack, free_port
from shared.contracts import SelectResponse
from shared.settings import REPO_ROOT, Settings

pytestmark = pytest.mark.e2e
PUSH = Settings(spec="push")


@pytest.fixture(scope="module")
def push_stack(tmp_path_factory):
    missing = [p for p in (PUSH.world_model_checkpoint / "config.json", PUSH.segmentation_prototypes) if not p.is_file()]
    if missing:
        pytest.skip(f"the push checkpoints are not shipped yet: {', '.join(map(str, missing))}")
    out = tmp_path_factory.mktemp("e2e_push")
    running = Stack(SERVICES, ports={name: free_port() for name in SERVICES}, log_dir=out / "logs",
                    env={"REOI_SPEC": "push", "REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": "60",
                         "REOI_DEFAULT_DEADLINE_MS": "300000"}, ready_timeout_s=300)
    running.__enter__()       # starts the six processes and waits on every /readyz
    try:
        yield running
    finally:
        running.stop()


def _get(stack, name: str, path: str) -> httpx.Response:
    headers = stack.robot_headers if name == "gateway" else stack.service_headers
    return httpx.get(stack.urls[name] + path, headers=headers, timeout=10, trust_env=False)


def test_all_six_serve_info_for_the_push_spec(push_stack):
    infos = {name: _get(push_stack, name, "/v1/info").json() for name in push_stack.urls}
    assert set(infos) == set(SERVICES)
    for name, info in infos.items():
        assert info["service"] == name and info["ready"] is True, info
        assert info["spec"] == infos["gateway"]["spec"]
    spec = infos["gateway"]["spec"]
    assert spec["name"] == "push" and spec["image"] == {"height": 96, "width": 96} and spec["action"]["dim"] == 2
    assert set(infos["gateway"]["stages"].values()) == {"agrees"}
    assert infos["depth"]["backend"] == "plane" and infos["verifier"]["model_name"].endswith("push_to_zone")
    assert "prototypes" in infos["segmentation"]["model_name"]


def test_select_on_a_push_scene_is_answered_by_every_stage(push_stack):
    from sim.distractor_spec import load_distractors
    from sim.push.plans import sample_plans
    from sim.push.simulator import PushSimulator

    sim = PushSimulator.from_seed(7, load_distractors(REPO_ROOT / "sim" / "push" / "distractors" / "default.json"))
    frame = sim.reset()
    plans, _ = sample_plans(sim.scene, 4, np.random.default_rng(7), steps=8)
    ok, png = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    body = {"observation": base64.b64encode(png.tobytes()).decode(), "proprio": frame.proprio.tolist(),
            "plans": plans.tolist(), "mode": "reoi"}
    response = httpx.post(push_stack.urls["gateway"] + "/v1/select", json=body, headers=push_stack.robot_headers,
                          timeout=120, trust_env=False)
    assert response.status_code == 200, response.text
    answer = SelectResponse.model_validate_json(response.content)
    assert answer.decision in ("execute", "escalate") and len(answer.plans) == 4
    assert not any(p.reason.startswith("stage ") for p in answer.plans), "every stage answered"
    assert {"rollout_safety", "distractors", "rollout_plans", "verify", "total"} <= set(answer.timings_ms)
    assert answer.decision == "escalate" or answer.plans[answer.selected].status == "safe"
