"""Provider side: each real service (its ASGI app, embedded backend) answers the recorded requests
with a response the contract accepts and the recording's structure: same keys, tensor shapes and
dtypes, list lengths, and the same instance ids/labels and verdict indices. Values that tuning or
retraining may change (pixels, depths, scores, flags, reasons) are not compared. A service whose
checkpoint is missing is skipped."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from shared.contracts import DepthResponse, DistractorResponse, InpaintResponse, RolloutResponse, SegmentResponse, VerifyResponse
from shared.settings import Settings
from tests.auth_fixtures import SERVICE_HEADERS
from tests.contracts.hops import MODES, RECORDINGS, load_hops
from tests.contracts.services import service_app

RESPONSES = {"/v1/rollout": RolloutResponse, "/v1/segment": SegmentResponse, "/v1/inpaint": InpaintResponse,
             "/v1/depth": DepthResponse, "/v1/distractors": DistractorResponse, "/v1/verify": VerifyResponse}


KEPT = ("id", "index", "label")   # deterministic identities: instance ids/labels, verdict and score indices
OPTIONAL = ("selected", "unsafe_step")  # null or a number, depending on the verdict


def structure(value, key: str | None = None):
    """A body reduced to its skeleton: keys, list lengths, tensors as (dtype, shape), the KEPT values;
    every other value (scores, reasons, flags, pixels) as its type name."""
    if isinstance(value, dict):
        if {"dtype", "shape", "data"} <= value.keys():
            return ("tensor", value["dtype"], tuple(value["shape"]))
        return {k: structure(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [structure(v, key) for v in value]
    if key in OPTIONAL:
        return "int | None"
    return value if key in KEPT else type(value).__name__


_apps: dict = {}


def _client(service: str) -> TestClient:
    if service not in _apps:
        try:
            _apps[service] = TestClient(service_app(service, Settings(record_dir=RECORDINGS / "unused")),
                                        headers=SERVICE_HEADERS)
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
    assert structure(got) == structure(recorded)
