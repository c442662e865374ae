"""What the gateway puts in its verify requests: the frames only for a verifier that reads pixels (its GET /v1/info
lists `frames`), and id maps in the narrowest dtype that holds their ids."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from gateway.agreement import reads_frames
from gateway.app import create_app
from shared.contracts import ServiceInfo
from shared.service import tensor_info
from shared.settings import Settings
from shared.spec import load_spec
from tests.auth_fixtures import ROBOT_HEADERS
from tests.gateway.fakes import FakeStages, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2
FRAMES = tensor_info("frames", "uint8", [-1, -1, 64, 64, 3])


class PixelVerifierStages(FakeStages):
    """FakeStages whose verifier says it reads the frames (a VLM, a colour rule)."""

    async def stage_infos(self):
        infos = await super().stage_infos()
        infos["verifier"] = infos["verifier"].model_copy(update={"inputs": [FRAMES]})
        return infos


def _verify_request(stages: FakeStages, tmp_path, probe: bool = True):
    with TestClient(create_app(Settings(record_dir=tmp_path), stages=stages), headers=ROBOT_HEADERS) as client:
        if probe:
            assert client.get("/readyz").status_code == 200
        answer = client.post("/v1/select", json={"observation": observation_png(), "plans": PLANS})
        assert answer.status_code == 200 and answer.json()["decision"] == "execute", answer.text
    return stages.requests("verifier")[-1]


def test_a_layers_only_verifier_gets_no_frames_and_narrow_id_maps(tmp_path):
    request = _verify_request(FakeStages(), tmp_path)
    assert request.frames is None
    assert request.id_maps.dtype == "uint8" and request.id_maps.shape[:2] == [2, 6]


@pytest.mark.parametrize("probe", [True, False], ids=["after-readiness", "before-any-probe"])
def test_a_verifier_that_reads_pixels_gets_the_frames(tmp_path, probe):
    """Also before the gateway has read any stage's info: unknown means send them."""
    stages = PixelVerifierStages() if probe else FakeStages()
    request = _verify_request(stages, tmp_path, probe=probe)
    assert request.frames is not None and request.frames.shape == [2, 6, 64, 64, 3]


def test_only_a_ready_verifier_that_leaves_frames_out_goes_without():
    kitchen = load_spec("kitchen").info()
    info = ServiceInfo(service="verifier", ready=True, inputs=[], outputs=[], spec=kitchen)
    assert reads_frames(info) is False
    assert reads_frames(info.model_copy(update={"inputs": [FRAMES]})) is True
    assert reads_frames(info.model_copy(update={"ready": False})) is True   # still loading: its backend is unknown
    assert reads_frames("GET /v1/info failed: ConnectError") is True and reads_frames(None) is True
