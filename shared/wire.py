"""Binary tensor bodies, the internal hops' alternative to JSON with base64 (after KServe v2's binary
tensor extension). A client asks for one with `Content-Type` / `Accept: application/vnd.reoi.tensors`;
JSON stays accepted everywhere and is the default.

    4 bytes   little-endian uint32: length L of the JSON header
    L bytes   the JSON header: the message as its pydantic contract dumps it, except that each Tensor is
              {"dtype", "shape", "buffer": [offset, length]} (offset from the start of the data section)
    padding   zeros up to a multiple of ALIGN bytes from the body's start
    data      each tensor's C-order little-endian bytes, each starting at a multiple of ALIGN

The contracts in shared.contracts stay the one description of each message: the header is validated by
the same model as the JSON body. Decoding does not copy the tensors: each becomes an np.frombuffer view
of the body, checked against its dtype and shape first (a bad one is a TensorDecodeError naming the
field, a 422 at a service).
"""

from __future__ import annotations

import functools
import json
import struct
from typing import Any, AsyncIterator, Iterator, TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from shared.tensors import BUFFERS_CONTEXT, Tensor, TensorDecodeError, byte_count

MEDIA_TYPE = "application/vnd.reoi.tensors"
JSON_MEDIA_TYPE = "application/json"
CHUNK_BYTES = 1 << 20  # a streamed body is written in views of this size
ALIGN = 64  # every buffer starts at a multiple of this from the body's start (any dtype's alignment)
_PREFIX = struct.Struct("<I")
_TENSOR_KEYS = {"dtype", "shape", "buffer"}

ModelT = TypeVar("ModelT", bound=BaseModel)


def _pad(n: int) -> int:
    return -n % ALIGN


def encode_parts(message: BaseModel) -> list[bytes | memoryview]:
    """A message -> its binary body as parts to send one after the other: the header, then each tensor's
    bytes as a view of its array (no copy) and its padding. `encode` joins them."""
    buffers: list[memoryview] = []
    offset = 0

    def add(raw: memoryview) -> list[int]:
        nonlocal offset
        at = offset
        buffers.append(raw)
        offset += raw.nbytes + _pad(raw.nbytes)
        return [at, raw.nbytes]

    header = message.model_dump_json(context={BUFFERS_CONTEXT: add}).encode()
    parts: list[bytes | memoryview] = [_PREFIX.pack(len(header)) + header + bytes(_pad(_PREFIX.size + len(header)))]
    for raw in buffers:
        parts += [raw, bytes(_pad(raw.nbytes))]
    return parts


def tensor_bytes_at_most(message: Any, limit: int) -> bool:
    """Whether the tensors anywhere in `message` (its fields, lists and dicts, nested) hold at most `limit` bytes
    together, from their declared shapes; the walk stops at the first one past it."""
    left = limit

    def within(node: Any) -> bool:
        nonlocal left
        if isinstance(node, Tensor):
            left -= byte_count(node.shape, node.dtype)
            return left >= 0
        if isinstance(node, BaseModel):
            return all(within(getattr(node, name)) for name in type(node).model_fields)
        if isinstance(node, (list, tuple)):
            return all(within(item) for item in node)
        if isinstance(node, dict):
            return all(within(value) for value in node.values())
        return True

    return within(message)


def encode(message: BaseModel) -> bytes:
    """A message -> its binary body (one copy of each tensor's bytes, into the body)."""
    return b"".join(encode_parts(message))


def body_length(parts: list[bytes | memoryview]) -> int:
    return sum(memoryview(p).nbytes for p in parts)


def chunks(parts: list[bytes | memoryview], size: int = CHUNK_BYTES) -> Iterator[memoryview]:
    """The parts as views of at most `size` bytes: a socket write of a view is not copied whole into the
    transport's buffer (asyncio copies what the socket does not take at once)."""
    for part in parts:
        view = memoryview(part)
        for at in range(0, view.nbytes, size):
            yield view[at:at + size]


def decode(body: bytes | bytearray | memoryview) -> dict:
    """A binary body -> the message as a dict whose tensors are Tensor objects (views of `body`), ready for
    `Model.model_validate`. TensorDecodeError (naming the field) if it is malformed."""
    view = memoryview(body).cast("B")
    if view.nbytes < _PREFIX.size:
        raise TensorDecodeError("body", f"{view.nbytes} bytes is too short for a binary tensor body")
    (length,) = _PREFIX.unpack_from(view, 0)
    if _PREFIX.size + length > view.nbytes:
        raise TensorDecodeError("body", f"the header declares {length} bytes, the body has {view.nbytes - _PREFIX.size}")
    raw = bytes(view[_PREFIX.size:_PREFIX.size + length])
    start = _PREFIX.size + length
    data = view[start + _pad(start):]
    try:  # each tensor reference becomes its Tensor as the parser meets it (no walk over the header afterwards)
        header = json.loads(raw, object_hook=functools.partial(_tensor_or_dict, data))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TensorDecodeError("body", f"the header is not JSON ({exc})") from None
    except TensorDecodeError:  # a bad reference: parse again, walking with the field names, to name its field
        header = json.loads(raw)
        if isinstance(header, dict):
            _resolve(header, data, ())
        raise
    if not isinstance(header, dict):
        raise TensorDecodeError("body", "the header is not a JSON object")
    return header


def _is_reference(node: dict) -> bool:
    return "buffer" in node and set(node) <= _TENSOR_KEYS


def _tensor_or_dict(data: memoryview, node: dict) -> Any:
    return _tensor(node, data, "body") if _is_reference(node) else node


def _resolve(node: Any, data: memoryview, path: tuple) -> Any:
    """`node` with every tensor reference replaced by its Tensor, in place, naming the field of a bad one (the slow
    path of `decode`, for its error). Only containers are visited."""
    if isinstance(node, dict):
        if _is_reference(node):
            return _tensor(node, data, ".".join(map(str, path)) or "body")
        items = node.items()
    else:
        items = enumerate(node)
    for key, value in items:
        if isinstance(value, (dict, list)):
            node[key] = _resolve(value, data, (*path, key))
    return node


def _tensor(node: dict, data: memoryview, field: str) -> Tensor:
    try:
        tensor = Tensor(dtype=node.get("dtype"), shape=node.get("shape"), data="")
    except ValidationError as exc:
        problem = exc.errors()[0]
        where = ".".join(str(p) for p in problem["loc"])
        raise TensorDecodeError(field, f"{where}: {problem['msg']}") from None
    ref = node["buffer"]
    if not (isinstance(ref, list) and len(ref) == 2 and all(type(v) is int and v >= 0 for v in ref)):
        raise TensorDecodeError(field, f"buffer must be [offset, length] of two non-negative integers, got {ref!r}")
    if any(s < 0 for s in tensor.shape):
        raise TensorDecodeError(field, f"negative dimension in shape {tensor.shape}")
    offset, length = ref
    expected = byte_count(tensor.shape, tensor.dtype)
    if length != expected:
        raise TensorDecodeError(field, f"buffer has {length} bytes, shape {tensor.shape} of {tensor.dtype} needs {expected}")
    if offset + length > data.nbytes:
        raise TensorDecodeError(field, f"buffer [{offset}, {length}] runs past the body's {data.nbytes} data bytes")
    dtype = np.dtype(tensor.dtype).newbyteorder("<")
    array = np.frombuffer(data[offset:offset + length], dtype=dtype).reshape(tensor.shape)
    tensor._array = array.astype(dtype.newbyteorder("="), copy=False)
    return tensor


async def stream(parts: list[bytes | memoryview]) -> AsyncIterator[memoryview]:
    """`chunks(parts)` as an async iterator (an httpx request body)."""
    for chunk in chunks(parts):
        yield chunk


def parse(body: bytes | bytearray | memoryview, model: type[ModelT]) -> ModelT:
    """A binary body -> `model` (pydantic ValidationError for a header the contract rejects)."""
    return model.model_validate(decode(body))


def is_binary(content_type: str | None) -> bool:
    return content_type is not None and content_type.split(";", 1)[0].strip().lower() == MEDIA_TYPE


def accepts_binary(accept: str | None) -> bool:
    """Whether an Accept header lists the binary type (with q > 0)."""
    for item in (accept or "").split(","):
        media, *params = (part.strip() for part in item.split(";"))
        if media.lower() == MEDIA_TYPE:
            q = next((p[2:] for p in params if p.lower().startswith("q=")), "1")
            try:
                return float(q) > 0
            except ValueError:
                return False
    return False
