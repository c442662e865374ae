"""The HTTP layer with a fake backend: batching, per-instance depth, 422s naming the field, readiness."""

import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.depth.app import create_app
from services.depth.backends import load_backend
from services.depth.backends.base import DepthBackend
from shared.settings import Settings
from shared.tensors import encode_array
from tests.auth_fixtures import SERVICE_HEADERS


class RowDepth(DepthBackend):
    """depth = 1 + row / 10 everywhere; counts forward passes."""

    name = "fake"
    calls = 0

    @property
    def model(self):
        return "rows"

    def estimate(self, images):
        self.calls += 1
        n, h, w, _ = images.shape
        return np.broadcast_to((1 + np.arange(h, dtype=np.float32) / 10)[None, :, None], (n, h, w)).copy()


@pytest.fixture()
def client():
    app = create_app(Settings())
    app.state.backend = RowDepth()
    with TestClient(app, headers=SERVICE_HEADERS) as c:
        yield c


def _images(n):
    return encode_array(np.zeros((n, 64, 64, 3), np.uint8)).model_dump()


def test_batch_in_one_pass_with_instance_depth(client):
    ids = np.zeros((2, 64, 64), np.int32)
    ids[0, 10:12] = 3
    ids[1, 40] = 5
    r = client.post("/v1/depth", json={"images": _images(2), "id_maps": encode_array(ids).model_dump()})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["backend"] == "fake" and body["depth"]["shape"] == [2, 64, 64]
    assert client.app.state.backend.calls == 1
    assert body["instance_depth"] == [[{"id": 3, "depth": pytest.approx(2.05)}], [{"id": 5, "depth": pytest.approx(5.0)}]]


def test_without_id_maps(client):
    body = client.post("/v1/depth", json={"images": _images(1)}).json()
    assert body["instance_depth"] is None


@pytest.mark.parametrize(
    "payload, field",
    [
        ({"images": encode_array(np.zeros((1, 32, 32, 3), np.uint8)).model_dump()}, "images"),
        ({"images": encode_array(np.zeros((1, 64, 64, 3), np.float32)).model_dump()}, "images"),
        ({"images": _images(0)}, "images"),
        ({"images": _images(2), "id_maps": encode_array(np.zeros((1, 64, 64), np.int32)).model_dump()}, "id_maps"),
        ({"images": {"dtype": "uint8", "shape": [1, 64, 64, 3], "data": "AAAA"}}, "images"),
        ({}, "images"),
    ],
)
def test_bad_input_is_422_naming_the_field(client, payload, field):
    r = client.post("/v1/depth", json=payload)
    assert r.status_code == 422
    assert field in [d["field"] for d in r.json()["detail"]]


def test_readiness():
    app = create_app(Settings())
    app.state.backend = RowDepth()
    with TestClient(app, headers=SERVICE_HEADERS) as c:
        assert c.get("/readyz").json() == {"service": "depth", "ready": True, "backend": "fake", "model": "rows", "error": None}


def test_not_ready_before_the_backend_loads():
    with TestClient(create_app(Settings(depth_backend="missing")), headers=SERVICE_HEADERS) as c:
        assert c.post("/v1/depth", json={"images": _images(1)}).status_code == 503
        # the load thread fails with the unknown name; /readyz stays 503 and says why
        assert c.get("/readyz").status_code == 503


def test_unknown_backend_lists_the_known_ones():
    with pytest.raises(ValueError, match="embedded"):
        load_backend(Settings(depth_backend="missing"))
