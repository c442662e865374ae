"""Provider side: each real service (its ASGI app, embedded backend) answers the recorded requests
with a response the contract accepts and the recording's structure: same keys, tensor shapes and
dtypes, and the same instance ids/labels, distractor ids and verdicts where the backend is
deterministic (segmentation, inpainting, verifier). Models (world model, depth) may be retrained,
so their pixel values are not compared. A service whose checkpoint is missing is skipped."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from shared.contracts import DepthResponse, DistractorResponse, InpaintResponse, RolloutResponse, SegmentResponse, VerifyResponse
from shared.settings import Settings
from tests.contracts.hops import MODES, RECORDINGS, load_hops
from tests.contracts.services import service_app

RESPONSES = {"/v1/rollout": RolloutResponse, "/v1/segment": SegmentResponse, "/v1/inpaint": InpaintResponse,
             "/v1/depth": DepthResponse, "/v1/distractors": DistractorResponse, "/v1/verify": VerifyResponse}


def structure(value):
    """A body with tensors reduced to (dtype, shape) and free text dropped."""
    if isinstance(value, dict):
        if {"dtype", "shape", "data"} <= value.keys():
            return ("tensor", value["dtype"], tuple(value["shape"]))
        return {k: structure(v) for k, v in value.items() if k not in ("reason", "model", "overlays")}
    if isinstance(value, list):
        return [structure(v) for v in value]
    return type(value).__name__ if isinstance(value, float) else value


def _shape_only(value):
    """Tensors and the value-dependent parts only (for model outputs)."""
    s = structure(value)
    return {k: v for k, v in s.items() if isinstance(v, tuple)} if isinstance(s, dict) else s


_apps: dict = {}


def _client(service: str) -> TestClient:
    if service not in _apps:
        try:
            _apps[service] = TestClient(service_app(service, Settings(record_dir=RECORDINGS / "unused")))
        except FileNotFoundError as exc:  # no trained checkpoint on this machine
            _apps[service] = exc
    if isinstance(_apps[service], Exception):
        pytest.skip(f"{service} backend not available: {_apps[service]}")
    return _apps[service]


def _cases():
    if not (RECORDINGS / "manifest.json").exists():
        return []
    return [pytest.param(mode, n, id=f"{mode}-{n:02d}-{h.service}-{h.op}") for mode in MODES
            for n, h in enumerate(load_hops(mode))]


@pytest.mark.parametrize("mode, index", _cases())
def test_service_answers_the_recorded_request(mode, index):
    hop = load_hops(mode)[index]
    response = _client(hop.service).post(hop.path, json=hop.request)
    assert response.status_code == hop.status == 200, response.text[:500]
    RESPONSES[hop.path].model_validate_json(response.content)
    got, recorded = response.json(), hop.response
    assert set(got) == set(recorded)
    if hop.service in ("world_model", "depth"):
        assert _shape_only(got) == _shape_only(recorded)
    else:
        assert structure(got) == structure(recorded)
    if hop.path == "/v1/segment" and recorded.get("overlays") is not None:
        assert len(got["overlays"]) == len(recorded["overlays"])
