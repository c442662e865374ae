"""shared.wire: every contract round-trips in both encodings; tensors decode as views, checked first."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from pydantic import BaseModel

from shared import wire
from shared.tensors import Tensor, TensorDecodeError, encode_array
from tests.wire.examples import contract_classes, examples

EXAMPLES = examples()


def test_every_contract_has_an_example():
    assert contract_classes() - set(EXAMPLES) == set()


def _tensors(node) -> list[Tensor]:
    if isinstance(node, Tensor):
        return [node]
    if isinstance(node, (list, tuple)):
        return [t for v in node for t in _tensors(v)]
    if isinstance(node, BaseModel):
        return [t for name in type(node).model_fields for t in _tensors(getattr(node, name))]
    return []


@pytest.mark.parametrize("model", list(EXAMPLES), ids=lambda m: m.__name__)
def test_round_trip_in_both_encodings(model):
    message = EXAMPLES[model]
    from_json = model.model_validate_json(message.model_dump_json())
    from_binary = wire.parse(wire.encode(message), model)
    assert from_json == message and from_binary == message
    assert from_binary.model_dump() == from_json.model_dump() == message.model_dump()
    for sent, got in zip(_tensors(message), _tensors(from_binary)):
        assert np.array_equal(got.to_numpy(), sent.to_numpy()) and got.to_numpy().dtype == sent.to_numpy().dtype


def test_binary_tensors_are_views_of_the_body_not_copies():
    frames = np.arange(2 * 3 * 4 * 4 * 3, dtype=np.uint8).reshape(2, 3, 4, 4, 3)
    body = wire.encode(EXAMPLES[next(m for m in EXAMPLES if m.__name__ == "ReimagineResponse")].model_copy(
        update={"frames": encode_array(frames)}))
    decoded = wire.decode(body)["frames"].to_numpy()
    assert np.array_equal(decoded, frames) and not decoded.flags.writeable
    assert np.shares_memory(decoded, np.frombuffer(body, np.uint8))


def test_buffers_are_aligned_and_the_header_is_json():
    message = EXAMPLES[next(m for m in EXAMPLES if m.__name__ == "VerifyRequest")]
    body = wire.encode(message)
    (length,) = struct.unpack_from("<I", body)
    header = json.loads(body[4:4 + length])
    assert header["instruction"] == "pick" and "data" not in header["frames"]
    start = 4 + length + (-(4 + length) % wire.ALIGN)
    refs = [header["frames"]["buffer"], header["id_maps"]["buffer"], header["depth"]["buffer"],
            *[layer[k]["buffer"] for layer in header["static_layers"] for k in ("mask", "depth")]]
    assert all((start + offset) % wire.ALIGN == 0 for offset, _ in refs)
    assert refs[0] == [0, 2 * 2 * 8 * 8 * 3]


def test_json_dumps_of_an_encoded_tensor_carry_base64():
    tensor = encode_array(np.array([[1, 2], [3, 4]], np.int16))
    assert tensor.data == ""  # no base64 until it is dumped
    dumped = tensor.model_dump()
    assert dumped["data"] and Tensor.model_validate(dumped).to_numpy().tolist() == [[1, 2], [3, 4]]
    assert Tensor.model_validate_json(tensor.model_dump_json()) == tensor


def _body(header: dict, data: bytes = b"") -> bytes:
    raw = json.dumps(header).encode()
    start = 4 + len(raw)
    return struct.pack("<I", len(raw)) + raw + bytes(-start % wire.ALIGN) + data


@pytest.mark.parametrize("body, field, words", [
    (b"\x01", "body", "too short"),
    (struct.pack("<I", 99) + b"{}", "body", "declares 99 bytes"),
    (struct.pack("<I", 3) + b"{x}", "body", "not JSON"),
    (_body([1, 2]), "body", "not a JSON object"),
    (_body({"images": {"dtype": "uint8", "shape": [2, 2], "buffer": [0, 3]}}, bytes(4)), "images", "needs 4"),
    (_body({"images": {"dtype": "uint8", "shape": [2, 2], "buffer": [8, 4]}}, bytes(4)), "images", "runs past"),
    (_body({"images": {"dtype": "float64", "shape": [1], "buffer": [0, 8]}}, bytes(8)), "images", "dtype"),
    (_body({"images": {"dtype": "uint8", "shape": [-1, 2], "buffer": [0, 0]}}), "images", "negative"),
    (_body({"images": {"dtype": "uint8", "shape": [2], "buffer": [0]}}, bytes(2)), "images", "[offset, length]"),
    (_body({"images": {"dtype": "uint8", "shape": [2**40, 2**40], "buffer": [0, 0]}}), "images", "needs"),
    (_body({"static_layers": [{"id": 1, "mask": {"dtype": "uint8", "shape": [1], "buffer": [0, 5]},
                               "depth": {"dtype": "float32", "shape": [1], "buffer": [0, 4]}}]}, bytes(8)),
     "static_layers.0.mask", "needs 1"),
])
def test_a_malformed_body_names_the_field(body, field, words):
    with pytest.raises(TensorDecodeError) as err:
        wire.decode(body)
    assert err.value.field == field and words in err.value.message


@pytest.mark.parametrize("accept, binary", [
    (None, False), ("application/json", False), (wire.MEDIA_TYPE, True),
    (f"{wire.MEDIA_TYPE}, application/json;q=0.5", True), (f"application/json, {wire.MEDIA_TYPE};q=0", False),
    (f"{wire.MEDIA_TYPE};q=junk", False),
])
def test_accept_negotiation(accept, binary):
    assert wire.accepts_binary(accept) is binary
