"""The HTTP layer: both routes end to end on the geometric backend, 422s naming the field, readiness."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.verifier.app import create_app
from services.verifier.backends import load_backend
from services.verifier.backends.geometric import GeometricBackend
from shared.settings import Settings
from shared.tensors import Tensor, encode_array, encode_ids
from tests.auth_fixtures import SERVICE_HEADERS
from tests.verifier.layers import pick_and_place, plans, static_layer

BOX = (24, 36, 26, 38)


@pytest.fixture()
def client():
    app = create_app(Settings())
    app.state.backend = GeometricBackend()
    with TestClient(app, headers=SERVICE_HEADERS) as c:
        yield c


def verify_payload(via_depths=(0.80, 0.55)) -> dict:
    id_maps, depth, instances = plans(*(pick_and_place(via_depth=d) for d in via_depths))
    frames = np.zeros((*id_maps.shape, 3), np.uint8)
    return {
        "instruction": "put the pepper in the pan",
        "frames": encode_array(frames).model_dump(), "id_maps": encode_array(id_maps).model_dump(),
        "depth": encode_array(depth).model_dump(),
        "instances": [[[i.model_dump() for i in step] for step in plan] for plan in instances],
        "static_layers": [static_layer(BOX, 0.82).model_dump()],
    }


def test_verify_selects_the_safe_plan(client):
    r = client.post("/v1/verify", json=verify_payload())
    assert r.status_code == 200, r.text
    body = r.json()
    assert (body["decision"], body["selected"], body["backend"]) == ("execute", 1, "geometric")
    assert [v["status"] for v in body["verdicts"]] == ["unsafe", "safe"]
    assert body["verdicts"][0]["unsafe_step"] == 4


def test_verify_escalates_when_every_plan_is_unsafe(client):
    body = client.post("/v1/verify", json=verify_payload((0.80, 0.81))).json()
    assert (body["decision"], body["selected"]) == ("escalate", None)


def distractor_payload() -> dict:
    frame0 = np.full((64, 64, 3), 210, np.uint8)
    frame0[20:30, 20:30] = (120, 60, 160)
    id_map = np.zeros((64, 64), np.int32)
    id_map[20:30, 20:30] = 7
    return {
        "frame0": encode_array(frame0).model_dump(), "frame_k": encode_array(np.full_like(frame0, 210)).model_dump(),
        "id_map": encode_array(id_map).model_dump(),
        "instances": [{"id": 7, "label": "object", "name": "object", "score": 0.9, "bbox": [20, 20, 30, 30], "area": 100}],
    }


def test_distractors_flags_a_vanished_object(client):
    r = client.post("/v1/distractors", json=distractor_payload())
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["distractor_ids"] == [7] and body["scores"][0]["flagged"] and body["backend"] == "geometric"


def _bad(payload: dict, path: str, value) -> dict:
    keys = path.split(".")
    node = payload
    for key in keys[:-1]:
        node = node[int(key)] if key.isdigit() else node[key]
    node[keys[-1]] = value
    return payload


@pytest.mark.parametrize(("route", "make", "path", "value", "field"), [
    ("/v1/verify", verify_payload, "depth", encode_array(np.zeros((2, 6, 64, 64), np.float16)).model_dump(), "depth"),
    ("/v1/verify", verify_payload, "id_maps", encode_array(np.zeros((2, 5, 64, 64), np.int32)).model_dump(), "id_maps"),
    ("/v1/verify", verify_payload, "depth", encode_array(np.full((2, 6, 64, 64), np.nan, np.float32)).model_dump(), "depth"),
    ("/v1/verify", verify_payload, "instances", [[[]] * 6], "instances"),
    ("/v1/verify", verify_payload, "static_layers.0.mask", encode_array(np.zeros((32, 32), np.uint8)).model_dump(),
     "static_layers.0.mask"),
    ("/v1/verify", verify_payload, "frames.data", "!!not base64", "frames"),
    ("/v1/verify", verify_payload, "instruction", "", "instruction"),
    ("/v1/distractors", distractor_payload, "frame_k", encode_array(np.zeros((64, 64), np.uint8)).model_dump(), "frame_k"),
    ("/v1/distractors", distractor_payload, "id_map", encode_array(np.zeros((64, 64), np.int64)).model_dump(), "id_map"),
    ("/v1/distractors", distractor_payload, "instances.0.label", "kettle", "instances.0.label"),
    ("/v1/distractors", distractor_payload, "k", 0, "k"),
])
def test_bad_input_is_a_422_naming_the_field(client, route, make, path, value, field):
    r = client.post(route, json=_bad(make(), path, value))
    assert r.status_code == 422, r.text
    assert field in [d["field"] for d in r.json()["detail"]]


@pytest.mark.parametrize("side", [0, 1, 10])
def test_frames_smaller_than_the_ssim_window_are_a_422(client, side):
    """They were a 500 (skimage's win_size); 11 px is the window of ssim_sigma 1.5."""
    tiny = encode_array(np.zeros((side, side, 3), np.uint8)).model_dump()
    payload = {"frame0": tiny, "frame_k": tiny, "instances": [],
               "id_map": encode_array(np.zeros((side, side), np.int32)).model_dump()}
    r = client.post("/v1/distractors", json=payload)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["field"] == "frame0" and "SSIM window" in r.json()["detail"][0]["message"]


def test_duplicate_instance_ids_are_a_422(client):
    payload = distractor_payload()
    payload["instances"] *= 2
    r = client.post("/v1/distractors", json=payload)
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "instances"


def _settled(c: TestClient):
    """/readyz once the backend finished loading (it loads in a thread): ready, or failed with an error."""
    for _ in range(10_000):
        ready = c.get("/readyz")
        if ready.status_code == 200 or ready.json()["error"] is not None:
            return ready
    raise AssertionError("the backend never finished loading")


def test_readiness_names_the_backend():
    with TestClient(create_app(Settings())) as c:
        assert c.get("/healthz").status_code == 200
        ready = _settled(c)
        assert ready.status_code == 200 and ready.json()["backend"] == "geometric"


def test_unknown_backend_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="geometric"):
        load_backend(Settings(verifier_backend="gpt"))
    with TestClient(create_app(Settings(verifier_backend="gpt"))) as c:
        ready = _settled(c)
        assert ready.status_code == 503 and "unknown verifier_backend" in ready.json()["error"]


def test_a_layers_only_verifier_lists_no_frames_and_judges_without_them(client):
    info = client.get("/v1/info").json()
    assert [t["name"] for t in info["inputs"]] == ["id_maps", "depth"]
    assert info["inputs"][0]["datatype"] == "uint8|int16|int32"
    payload = verify_payload()
    with_frames = client.post("/v1/verify", json=payload).json()
    narrow = {**payload, "id_maps": encode_ids(Tensor.model_validate(payload["id_maps"]).to_numpy()).model_dump()}
    without = client.post("/v1/verify", json={k: v for k, v in narrow.items() if k != "frames"})
    assert without.status_code == 200, without.text
    assert narrow["id_maps"]["dtype"] == "uint8" and without.json() == with_frames


def test_a_verifier_that_reads_pixels_lists_frames_and_asks_for_them():
    app = create_app(Settings())
    app.state.backend = GeometricBackend(task_rule="push_to_zone")   # it may read the block's colour
    with TestClient(app, headers=SERVICE_HEADERS) as c:
        assert "frames" in [t["name"] for t in c.get("/v1/info").json()["inputs"]]
        r = c.post("/v1/verify", json={k: v for k, v in verify_payload().items() if k != "frames"})
    assert r.status_code == 422 and [d["field"] for d in r.json()["detail"]] == ["frames"] and "send them" in r.text


def test_id_maps_of_another_integer_dtype_are_refused_by_name(client):
    payload = {**verify_payload(), "id_maps": encode_array(np.zeros((2, 5, 64, 64), np.int64)).model_dump()}
    r = client.post("/v1/verify", json=payload)
    assert r.status_code == 422 and "id_maps" in [d["field"] for d in r.json()["detail"]]
    assert "uint8|int16|int32" in r.text
