"""The gateway's limits before work, deadlines and plausibility checks, over HttpStages in front of
FakeStages (mock HTTP): the real client, deadline header, answer cap and reason codes."""

from __future__ import annotations

import asyncio
import base64
import json

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from gateway.stages import HttpStages
from reoi.hostile import png_bomb
from shared.settings import Settings
from tests.auth_fixtures import ROBOT_HEADERS
from tests.gateway.fakes import FakeStages, fake_transports, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2


def select_body(**fields) -> dict:
    """Every request of this module is built here (auth headers, when added, go in `_post`)."""
    return {"observation": observation_png(), "plans": PLANS, **fields}


def _post(client: TestClient, body, **kwargs) -> httpx.Response:
    if isinstance(body, dict):
        return client.post("/v1/select", json=body, **kwargs)
    return client.post("/v1/select", content=body, headers={"content-type": "application/json"}, **kwargs)


def _client(tmp_path, fake=None, hook=None, **settings) -> TestClient:
    config = Settings(record_dir=tmp_path, **settings)
    stages = HttpStages(config, transports=fake_transports(fake or FakeStages(), hook))
    return TestClient(create_app(config, stages=stages), headers=ROBOT_HEADERS)


def test_over_http_fakes_the_plan_executes(tmp_path):
    with _client(tmp_path) as client:
        answer = _post(client, select_body()).json()
    assert answer["decision"] == "execute" and answer["reason_code"] == "verified"


@pytest.mark.parametrize("field", ["safty_plan", "deadline"])
def test_unknown_fields_are_422_naming_the_field(tmp_path, field):
    with _client(tmp_path) as client:
        response = _post(client, select_body(**{field: None}))
        reimagine = client.post("/v1/reimagine", json=select_body(**{field: 1}))
    assert response.status_code == 422 and response.json()["detail"][0]["field"] == field
    assert reimagine.status_code == 422 and reimagine.json()["detail"][0]["field"] == field


def test_a_chunked_body_past_the_limit_is_413(tmp_path):
    def pieces():
        yield b'{"observation": "'
        for _ in range(3):
            yield b"A" * 2**20
        yield b'"}'

    with _client(tmp_path, gateway_max_body_mb=1.0) as client:
        response = _post(client, pieces())
    assert response.status_code == 413 and response.json()["detail"][0]["field"] == "body"


def test_an_image_declaring_too_many_pixels_is_422_before_decoding(tmp_path):
    bomb = base64.b64encode(png_bomb(3000, 3000)).decode()
    fake = FakeStages()
    with _client(tmp_path, fake=fake, max_image_pixels=64 * 64) as client:
        response = _post(client, select_body(observation=bomb))
    detail = response.json()["detail"][0]
    assert response.status_code == 422 and detail["field"] == "observation" and "3000x3000" in detail["message"]
    assert fake.calls == []


def test_a_slow_stage_past_the_deadline_escalates_with_reason_deadline(tmp_path):
    seen = {}

    async def slow_depth(service, request):
        seen.setdefault(service, request.headers.get("x-request-deadline"))
        if service == "depth":
            await asyncio.sleep(5)
        return None

    with _client(tmp_path, hook=slow_depth) as client:
        answer = _post(client, select_body(deadline_ms=300)).json()
    assert answer["decision"] == "escalate" and answer["reason_code"] == "deadline"
    assert answer["plans"][0]["reason"] == "deadline passed before stage depth answered"
    assert 0 < float(seen["world_model"]) <= 300, "the remaining budget travels to the stages"


def test_the_header_deadline_applies_too(tmp_path):
    async def slow(service, request):
        await asyncio.sleep(5)

    with _client(tmp_path, hook=slow) as client:
        answer = _post(client, select_body(), headers={"X-Request-Deadline": "200"}).json()
    assert answer["reason_code"] == "deadline"


def test_an_oversized_stage_answer_fails_the_stage(tmp_path):
    async def huge(service, request):
        if service == "segmentation":
            return httpx.Response(200, content=b" " * (3 * 2**20))
        return None

    with _client(tmp_path, hook=huge, max_answer_mb=1.0) as client:
        answer = _post(client, select_body()).json()
    assert answer["decision"] == "escalate" and answer["plans"][0]["reason"] == "stage segmentation failed"


def test_stage_error_text_never_reaches_the_robot(tmp_path):
    with _client(tmp_path, fake=FakeStages(fail="verifier")) as client:
        response = _post(client, select_body())
    assert response.json()["plans"][0]["reason"] == "stage verifier failed"
    assert "Traceback" not in response.text and "boom" not in response.text


class Warped(FakeStages):
    """Depth or segmentation answers that are well-formed but impossible."""

    def __init__(self, depth_value=None, area_off=0, blank=False):
        super().__init__()
        self.depth_value, self.area_off, self.blank = depth_value, area_off, blank

    async def depth(self, request):
        answer = await super().depth(request)
        if self.depth_value is None:
            return answer
        from shared.tensors import encode_array
        depth = answer.depth.to_numpy().copy()
        depth[:, :4] = self.depth_value
        return answer.model_copy(update={"depth": encode_array(depth)})

    async def segment(self, request):
        answer = await super().segment(request)
        if self.area_off:
            answer.instances[0][0] = answer.instances[0][0].model_copy(update={"area": answer.instances[0][0].area + 1})
        return answer

    async def rollout(self, request):
        answer = await super().rollout(request)
        if self.blank:
            from shared.tensors import encode_array
            answer = answer.model_copy(update={"frames": encode_array(np.zeros(answer.frames.shape, np.uint8))})
        return answer


@pytest.mark.parametrize("fake, stage", [
    (Warped(depth_value=-5.0), "depth"), (Warped(depth_value=1e30), "depth"),
    (Warped(area_off=1), "segmentation"), (Warped(blank=True), "world_model"),
])
def test_implausible_answers_escalate_naming_the_stage(tmp_path, fake, stage):
    with _client(tmp_path, fake=fake) as client:
        answer = _post(client, select_body()).json()
    assert answer["decision"] == "escalate" and answer["reason_code"] == "implausible"
    assert answer["plans"][0]["reason"] == f"stage {stage} answered implausibly"
    (record,) = tmp_path.glob("decisions-*.jsonl")
    assert json.loads(record.read_text())["decision"] == "escalate"


def test_a_request_arriving_past_its_deadline_escalates_and_is_recorded(tmp_path):
    fake = FakeStages()
    with _client(tmp_path, fake=fake) as client:
        answer = _post(client, select_body(), headers={"X-Request-Deadline": "0"}).json()
    assert answer["decision"] == "escalate" and answer["reason_code"] == "deadline" and fake.calls == []
    (record,) = tmp_path.glob("decisions-*.jsonl")
    assert json.loads(record.read_text())["decision"] == "escalate"
