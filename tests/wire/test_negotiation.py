"""Binary bodies over HTTP: negotiated by Content-Type / Accept, JSON-only clients unchanged, every limit
still holds, a malformed body is a 422 naming the field."""

from __future__ import annotations

import asyncio
import json
import struct

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app as create_gateway
from services.segmentation.app import create_app
from shared import wire
from shared.client import AnswerTooLarge, ServiceClient
from shared.contracts import ReimagineResponse, SegmentRequest, SegmentResponse, SelectResponse
from shared.settings import Settings, get_settings
from shared.tensors import encode_array
from tests.auth_fixtures import ROBOT_HEADERS, SERVICE_TOKEN
from tests.gateway.fakes import FakeStages, observation_png
from tests.services.conftest import client_with_backend, error_fields, frames
from tests.services.test_segmentation_service import FakeSegmentation

BINARY = {"content-type": wire.MEDIA_TYPE, "accept": wire.MEDIA_TYPE}
PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 2


def _segment_body(n: int = 2) -> bytes:
    return wire.encode(SegmentRequest(images=encode_array(frames(n))))


@pytest.fixture
def client():
    with client_with_backend(create_app, FakeSegmentation(), max_body_mb=1.0) as c:
        yield c


def test_a_binary_request_gets_a_binary_answer_equal_to_the_json_one(client):
    binary = client.post("/v1/segment", content=_segment_body(), headers=BINARY)
    plain = client.post("/v1/segment", json=SegmentRequest(images=encode_array(frames(2))).model_dump())
    assert binary.status_code == plain.status_code == 200, binary.text
    assert binary.headers["content-type"] == wire.MEDIA_TYPE
    assert plain.headers["content-type"] == "application/json"  # a JSON-only client sees no change
    assert wire.parse(binary.content, SegmentResponse) == SegmentResponse.model_validate(plain.json())


@pytest.mark.parametrize("content_type, accept, answer_type", [
    (wire.MEDIA_TYPE, "application/json", "application/json"),
    ("application/json", wire.MEDIA_TYPE, wire.MEDIA_TYPE),
    (wire.MEDIA_TYPE, None, "application/json"),
])
def test_request_and_answer_encodings_are_negotiated_separately(client, content_type, accept, answer_type):
    body = _segment_body() if content_type == wire.MEDIA_TYPE else SegmentRequest(images=encode_array(frames(2))).model_dump_json()
    headers = {"content-type": content_type} | ({"accept": accept} if accept else {})
    response = client.post("/v1/segment", content=body, headers=headers)
    assert response.status_code == 200 and response.headers["content-type"] == answer_type


def test_a_malformed_binary_body_is_a_422_naming_the_field(client):
    body = bytearray(_segment_body())
    bad = bytes(body).replace(b'"buffer":[0,', b'"buffer":[9,', 1)  # the buffer now runs past the body
    response = client.post("/v1/segment", content=bad, headers=BINARY)
    assert response.status_code == 422 and error_fields(response) == ["images"], response.text
    assert response.headers["content-type"] == "application/json"
    truncated = client.post("/v1/segment", content=bytes(body[:3]), headers=BINARY)
    assert truncated.status_code == 422 and error_fields(truncated) == ["body"]


def test_the_contract_still_validates_the_binary_header(client):
    body = wire.encode(SegmentRequest.model_construct(images=encode_array(frames(1)), prompts=["x"] * 33, return_overlay=False))
    response = client.post("/v1/segment", content=body, headers=BINARY)
    assert response.status_code == 422 and error_fields(response) == ["prompts"]
    wrong = wire.encode(SegmentRequest(images=encode_array(np.zeros((1, 5, 5, 3), np.uint8))))
    response = client.post("/v1/segment", content=wrong, headers=BINARY)
    assert response.status_code == 422 and error_fields(response) == ["images"]


def test_the_batch_cap_and_the_body_cap_hold_for_binary_bodies(client):
    cap = get_settings().max_batch_images  # what SegmentationServing reads
    empty = wire.encode(SegmentRequest(images=encode_array(np.zeros((cap + 1, 0, 0, 3), np.uint8))))
    response = client.post("/v1/segment", content=empty, headers=BINARY)
    assert response.status_code == 422 and error_fields(response) == ["images"] and f"limit of {cap}" in response.text
    big = wire.encode(SegmentRequest(images=encode_array(np.zeros((1, 640, 640, 3), np.uint8))))  # 1.2 MB
    response = client.post("/v1/segment", content=big, headers=BINARY)
    assert response.status_code == 413


def _stage_client(encoding: str, **kw) -> tuple[ServiceClient, dict]:
    app = create_app(Settings(**kw))
    app.state.backend = FakeSegmentation()
    seen: dict = {}

    class Spy(httpx.ASGITransport):
        async def handle_async_request(self, request):
            seen["type"] = request.headers["content-type"]
            response = await super().handle_async_request(request)
            seen["answer_type"] = response.headers["content-type"]
            return response

    return ServiceClient("segmentation", "http://stage", 10.0, Spy(app=app), token=SERVICE_TOKEN, encoding=encoding), seen


@pytest.mark.parametrize("encoding, media", [("binary", wire.MEDIA_TYPE), ("json", "application/json")])
def test_the_service_client_speaks_either_encoding(encoding, media):
    async def scenario():
        client, seen = _stage_client(encoding)
        try:
            answer = await client.post("/v1/segment", SegmentRequest(images=encode_array(frames(3))), SegmentResponse)
        finally:
            await client.aclose()
        return answer, seen, client.last_bytes

    answer, seen, (sent, received) = asyncio.run(scenario())
    assert seen == {"type": media, "answer_type": media}
    assert answer.id_maps.to_numpy().shape == (3, 64, 64) and answer.instances[0][0].id == 1
    assert answer.id_maps.dtype == "uint8"   # a handful of ids travel in one byte each (shared.tensors.encode_ids)
    assert sent > 3 * 64 * 64 * 3 and received > 3 * 64 * 64


def test_the_answer_cap_holds_for_binary_answers():
    async def scenario():
        client, _ = _stage_client("binary")
        client.max_answer_bytes = 8_000  # the id maps alone are 3 x 64 x 64 x 1 = 12 kB
        try:
            await client.post("/v1/segment", SegmentRequest(images=encode_array(frames(3))), SegmentResponse)
        finally:
            await client.aclose()

    with pytest.raises(AnswerTooLarge):
        asyncio.run(scenario())


def test_the_robot_api_answers_json_unless_the_robot_asks_for_binary(tmp_path):
    app = create_gateway(Settings(record_dir=tmp_path / "records"), stages=FakeStages())
    body = {"observation": observation_png(), "plans": PLANS}
    with TestClient(app, headers=ROBOT_HEADERS) as client:
        plain = client.post("/v1/reimagine", json=body)
        binary = client.post("/v1/reimagine", json=body, headers={"accept": wire.MEDIA_TYPE})
        select = client.post("/v1/select", json=body, headers={"accept": wire.MEDIA_TYPE})
    assert plain.status_code == binary.status_code == select.status_code == 200
    assert plain.headers["content-type"] == "application/json"
    frames_json = ReimagineResponse.model_validate(plain.json()).frames
    frames_binary = wire.parse(binary.content, ReimagineResponse).frames
    assert frames_binary.shape == [2, 6, 64, 64, 3] and frames_binary == frames_json
    assert wire.parse(select.content, SelectResponse).decision in ("execute", "escalate")


def _with_header(body: bytes, edit) -> bytes:
    """`body` with its JSON header changed by `edit` (buffers kept, offsets unchanged)."""
    (length,) = struct.unpack_from("<I", body)
    start = 4 + length + (-(4 + length) % wire.ALIGN)
    header = json.loads(body[4:4 + length])
    edit(header)
    raw = json.dumps(header).encode()
    return struct.pack("<I", len(raw)) + raw + bytes(-(4 + len(raw)) % wire.ALIGN) + body[start:]


def test_the_plan_step_cap_and_huge_shapes_hold_for_binary_bodies():
    from services.world_model.app import create_app as create_world_model
    from shared.contracts import RolloutRequest

    class Backend:
        name, model, max_history = "fake", None, 3

    cap = get_settings().max_rollout_frames
    observations = encode_array(frames(1))
    with client_with_backend(create_world_model, Backend()) as client:
        many = wire.encode(RolloutRequest(observations=observations, plans=encode_array(np.zeros((cap + 1, 1, 4), np.float32))))
        response = client.post("/v1/rollout", content=many, headers=BINARY)
        assert response.status_code == 422 and error_fields(response) == ["plans"] and f"limit of {cap}" in response.text
        one = wire.encode(RolloutRequest(observations=observations, plans=encode_array(np.zeros((1, 1, 4), np.float32))))
        huge = _with_header(one, lambda header: header["plans"].update(shape=[2**40, 2**40, 4]))
        response = client.post("/v1/rollout", content=huge, headers=BINARY)
        assert response.status_code == 422 and error_fields(response) == ["plans"], response.text


def test_the_stage_client_reads_answers_in_large_pieces(monkeypatch):
    import httpcore

    from shared.client import SOCKET_READ_BYTES, read_in_large_pieces

    monkeypatch.setattr(httpcore.AsyncHTTP11Connection, "READ_NUM_BYTES", 64 * 1024)  # httpcore's default
    asyncio.run(ServiceClient("segmentation", "http://127.0.0.1:9", 1.0).aclose())
    assert httpcore.AsyncHTTP11Connection.READ_NUM_BYTES == SOCKET_READ_BYTES
    monkeypatch.setattr(httpcore.AsyncHTTP11Connection, "READ_NUM_BYTES", 4 * SOCKET_READ_BYTES)
    read_in_large_pieces()
    assert httpcore.AsyncHTTP11Connection.READ_NUM_BYTES == 4 * SOCKET_READ_BYTES, "it only ever grows"


def test_a_binary_answer_goes_out_as_its_parts_in_views_of_at_most_a_chunk():
    """`PartsResponse`: the header, then each array's bytes in views of <= CHUNK_BYTES, then the end; the
    bytes are the joined body and content-length says how many."""
    from shared.contracts import RolloutResponse
    from shared.routes import PartsResponse

    answer = RolloutResponse(frames=encode_array(np.arange(3 * 2**19, dtype=np.uint8).reshape(3, 2**19)), model="m")
    messages = []

    async def send(message):
        messages.append(message)

    async def scenario():
        await PartsResponse(wire.encode_parts(answer))({"type": "http"}, None, send)

    asyncio.run(scenario())
    start, *bodies = messages
    headers = dict(start["headers"])
    assert start["status"] == 200 and headers[b"content-type"].decode() == wire.MEDIA_TYPE
    body = b"".join(bytes(m["body"]) for m in bodies)
    assert body == wire.encode(answer) and int(headers[b"content-length"]) == len(body)
    assert [m["more_body"] for m in bodies] == [True] * (len(bodies) - 1) + [False]
    assert max(len(m["body"]) for m in bodies) <= wire.CHUNK_BYTES and len(bodies) >= 3


def test_httpcore_finds_the_event_loop_without_an_import_on_every_call():
    """httpcore asks sniffio which event loop runs on every lock, event and cancel shield of a call; without
    sniffio installed each ask is a failed import that searches sys.path again (a runtime dependency)."""
    import importlib.abc
    import sys

    from httpcore import _synchronization

    looked_up = []

    class Recorder(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            looked_up.append(name)
            return None

    async def ask(times: int) -> None:
        for _ in range(times):
            assert _synchronization.current_async_library() == "asyncio"

    asyncio.run(ask(1))  # the first ask may import it
    sys.meta_path.insert(0, recorder := Recorder())
    try:
        asyncio.run(ask(3))
    finally:
        sys.meta_path.remove(recorder)
    assert "sniffio" not in looked_up, "sniffio is missing: every stage call searches sys.path for it"


def test_small_bodies_are_made_and_read_on_the_event_loop_and_large_ones_in_a_thread(monkeypatch):
    """ServiceClient: encoding a request whose tensors hold at most INLINE_BYTES, and parsing an answer of at most
    that, cost less than a worker-thread handoff; larger ones leave the event loop."""
    import shared.client as client_module

    handed = []
    real = asyncio.to_thread

    async def to_thread(function, *args, **kwargs):
        handed.append(getattr(function, "func", function))
        return await real(function, *args, **kwargs)

    monkeypatch.setattr(client_module.asyncio, "to_thread", to_thread)

    async def post() -> SegmentResponse:
        client, _ = _stage_client("binary")
        try:
            return await client.post("/v1/segment", SegmentRequest(images=encode_array(frames(3))), SegmentResponse)
        finally:
            await client.aclose()

    small = asyncio.run(post())   # 3 x 64 x 64 x 3 bytes of images, a 12 kB answer
    assert handed == []
    monkeypatch.setattr(client_module, "INLINE_BYTES", 100)
    assert asyncio.run(post()) == small and handed == [wire.encode_parts, wire.parse]


def test_the_tensor_byte_walk_counts_every_nested_tensor_to_the_byte():
    from shared.contracts import StaticLayer, VerifyRequest

    layer = StaticLayer(id=1, label="object", mask=encode_array(np.zeros((4, 4), np.uint8)),
                        depth=encode_array(np.zeros((4, 4), np.float32)))
    request = VerifyRequest(instruction="x", id_maps=encode_array(np.zeros((1, 1, 4, 4), np.uint8)), instances=[[[]]],
                            depth=encode_array(np.zeros((1, 1, 4, 4), np.float32)), static_layers=[layer])
    total = 16 + 64 + 16 + 64   # id maps, depth, the layer's mask and depth
    assert wire.tensor_bytes_at_most(request, total) and not wire.tensor_bytes_at_most(request, total - 1)
