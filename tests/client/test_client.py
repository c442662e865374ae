"""reoi.client: typed selections, checks against GET /v1/info before sending, Retry-After, request ids."""

from __future__ import annotations

import asyncio
import json

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from reoi.client import AsyncClient, Client, ClientError, Selection
from shared.contracts import ServiceInfo
from shared.settings import Settings
from shared.spec import load_spec
from tests.gateway.fakes import FakeStages, scene
from tests.auth_fixtures import ROBOT_HEADERS

PLANS = np.array([[[0.0, 0.0, 0.3, 0.0]] * 6] * 2, np.float32)


@pytest.fixture
def stages():
    return FakeStages()


@pytest.fixture
def client(tmp_path, stages):
    with TestClient(create_app(Settings(record_dir=tmp_path), stages=stages), headers=ROBOT_HEADERS) as http:
        yield Client("http://testserver", http=http)


def test_select_returns_a_typed_selection(client):
    selection = client.select(observation=scene(), plans=PLANS, instruction="move the box", mode="reoi")
    assert isinstance(selection, Selection) and selection.execute and selection.selected is not None
    assert [v.index for v in selection.verdicts] == [0, 1] and selection.request_id
    assert "total" in selection.timings_ms and [d.mask_id for d in selection.distractors] == [1]
    assert client.info().spec.name == "kitchen"


@pytest.mark.parametrize("observation, plans, field", [
    (np.zeros((48, 64), np.uint8), PLANS, "observation"),
    (np.zeros((48, 64, 4), np.uint8), PLANS, "observation"),
    (scene().astype(np.float32), PLANS, "observation"),
    (scene(), PLANS[..., :2], "plans"),
    (scene(), np.repeat(PLANS, 17, axis=0), "plans"),
    (scene(), np.where(np.arange(4) == 2, 0.9, PLANS), "plans.0.0.2"),
    (scene(), np.where(np.arange(4) == 0, np.nan, PLANS), "plans.0.0.0"),
])
def test_requests_are_checked_against_the_spec_before_sending(client, stages, observation, plans, field):
    with pytest.raises(ClientError) as err:
        client.select(observation=observation, plans=plans)
    assert err.value.field == field and "spec 'kitchen'" in str(err.value) and err.value.request_id in str(err.value)
    assert stages.calls == []                        # nothing reached a stage


def test_a_frame_of_another_size_is_sent_and_fitted_by_the_gateway(client, stages):
    import cv2

    large = cv2.resize(scene(), (224, 224), interpolation=cv2.INTER_NEAREST)
    small = client.select(observation=scene(), plans=PLANS)
    selection = client.select(observation=large, plans=PLANS)
    assert (selection.decision, selection.selected) == (small.decision, small.selected)
    assert stages.requests("world_model")[-1].observations.shape == [1, 64, 64, 3]
    scale = 224 / 64                                 # the boxes are in the robot's 224-px pixels
    assert [d.bbox for d in selection.distractors] == [[round(v * scale) for v in d.bbox] for d in small.distractors]


def test_a_gateway_error_names_the_field_and_the_request_id(client):
    with pytest.raises(ClientError) as err:
        client.select(observation=scene(), plans=PLANS[..., :2], validate=False)
    assert err.value.status == 422 and err.value.field == "plans.0.0"
    assert f"(request {err.value.request_id})" in str(err.value) and len(err.value.request_id) == 32


def _info() -> dict:
    return ServiceInfo(service="gateway", ready=True, inputs=[], outputs=[], spec=load_spec("kitchen").info()).model_dump()


class Script:
    """A gateway that answers /v1/select from `answers` in turn (status, headers) and records the request ids."""

    def __init__(self, tmp_path, answers):
        self.answers, self.ids = list(answers), []
        with TestClient(create_app(Settings(record_dir=tmp_path), stages=FakeStages()), headers=ROBOT_HEADERS) as http:
            self.ok = http.post("/v1/select", json={"observation": encode(), "plans": PLANS.tolist()}).json()

    def __call__(self, request: httpx.Request) -> httpx.Response:
        if request.url.path == "/v1/info":
            return httpx.Response(200, json=_info())
        self.ids.append(request.headers["x-request-id"])
        status, headers = self.answers.pop(0) if self.answers else (200, {})
        if status != 200:
            return httpx.Response(status, headers=headers, json={"error": "busy", "detail": []})
        return httpx.Response(200, json=self.ok)


def encode() -> str:
    from shared.tensors import encode_png

    return encode_png(scene())


def test_429_and_503_are_retried_after_retry_after(tmp_path):
    script = Script(tmp_path, [(503, {"retry-after": "0"}), (429, {"retry-after": "0.01"})])
    with Client("http://gw", http=httpx.Client(transport=httpx.MockTransport(script))) as client:
        assert client.select(observation=scene(), plans=PLANS).decision == "execute"
    assert len(script.ids) == 3 and len(set(script.ids)) == 1       # one request id across the retries


def test_retries_run_out_with_an_error_naming_the_request(tmp_path):
    script = Script(tmp_path, [(503, {"retry-after": "0"})] * 3)
    with Client("http://gw", retries=2, http=httpx.Client(transport=httpx.MockTransport(script))) as client:
        with pytest.raises(ClientError) as err:
            client.select(observation=scene(), plans=PLANS)
    assert err.value.status == 503 and err.value.request_id == script.ids[-1] and len(script.ids) == 3
    assert "busy" in str(err.value)


def test_unreachable_gateway_is_a_client_error():
    def refuse(request):
        raise httpx.ConnectError("refused")

    with Client("http://gw", http=httpx.Client(transport=httpx.MockTransport(refuse))) as client:
        with pytest.raises(ClientError, match="GET /v1/info failed: ConnectError"):
            client.select(observation=scene(), plans=PLANS)


def test_api_key_is_sent_as_a_bearer_token(tmp_path):
    seen = []

    def handler(request):
        seen.append(request.headers.get("authorization"))
        return httpx.Response(200, json=_info())

    with Client("http://gw", api_key="s3cret", http=httpx.Client(transport=httpx.MockTransport(handler))) as client:
        client.info()
    assert seen == ["Bearer s3cret"]


def test_async_client(tmp_path):
    app = create_app(Settings(record_dir=tmp_path), stages=FakeStages())

    async def run():
        http = httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://gw", headers=ROBOT_HEADERS)
        async with AsyncClient("http://gw", http=http) as client:
            selection = await client.select(observation=scene(), plans=PLANS)
            with pytest.raises(ClientError, match="observation"):
                await client.select(observation=scene()[..., :2], plans=PLANS)
        await http.aclose()
        return selection

    assert asyncio.run(run()).execute
    assert json.loads(json.dumps(_info()))["spec"]["action"]["dim"] == 4
