"""Hypothesis fix-ups that take schemathesis' generated bodies past the first 422.

Schemathesis generates from the JSON schema, where a `Tensor` is any dtype, any shape and any string
of data, so nearly every generated body stops at the base64 or byte-count check. `reshape_tensors`
rewrites the body's tensors, most of the time, into ones that decode: a shape read off the field's
documented layout ("N,H,W,3 uint8") with small sizes drawn per letter (one size per letter per request,
so the fields agree with each other) and data of exactly the right length. In half of the rewritten
bodies each tensor may also be perturbed: one dimension off, another dtype, or a shape whose element
count overflows int64. Robot-facing images become PNGs of a drawn
size, and plans in-range actions. What is left of the body is schemathesis' own.
"""

from __future__ import annotations

import base64
import re
import typing

import numpy as np
from hypothesis import strategies as st
from pydantic import BaseModel

from shared.constants import ACTION_HIGH, ACTION_LOW
from shared.tensors import Tensor, encode_png

FRAME_SIZES = [(64, 64)] * 6 + [(1, 1), (2, 7), (11, 11), (0, 64)]  # H,W drawn together
COUNTS = [1, 1, 1, 2, 3, 0]
OVERFLOWING = [[2**32, 2**32], [2**70], [0, 2**40], [2**31, 2**31, 3], [1, 2**62, 2**3]]
MAX_BYTES = 4 * 2**20


def _layout(description: str) -> tuple[list[str], str]:
    """'N,H,W,3 uint8: ...' -> (['N', 'H', 'W', '3'], 'uint8')."""
    match = re.match(r"\s*([A-Za-z0-9_,]+)\s+(uint8|int16|int32|int64|float16|float32|bool)", description or "")
    if match is None:
        return [], "uint8"
    return match.group(1).split(","), match.group(2)


def _tensor_fields(model: type[BaseModel]) -> dict[str, tuple[list[str], str]]:
    fields = {}
    for name, info in model.model_fields.items():
        if Tensor in (info.annotation, *typing.get_args(info.annotation)):
            fields[name] = _layout(info.description or "")
    return fields


def _nested_models(model: type[BaseModel]) -> dict[str, type[BaseModel]]:
    """Fields holding a list of models (e.g. VerifyRequest.static_layers -> StaticLayer)."""
    nested = {}
    for name, info in model.model_fields.items():
        for arg in typing.get_args(info.annotation):
            if isinstance(arg, type) and issubclass(arg, BaseModel) and arg is not Tensor:
                nested[name] = arg
    return nested


def _values(draw, dtype: str, shape: list[int], name: str) -> bytes:
    count = int(np.prod(shape, dtype=object)) if shape else 1
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if dtype == "float32" and name == "plans" and shape and shape[-1] == 4:
        array = rng.uniform(ACTION_LOW, ACTION_HIGH, (count // 4, 4)).astype("<f4")
    elif dtype.startswith("float"):
        kind = draw(st.sampled_from(["range", "range", "raw"]))  # raw bytes: NaN, inf, huge values
        if kind == "raw":
            return rng.integers(0, 256, count * np.dtype(dtype).itemsize, dtype=np.uint8).tobytes()
        array = rng.uniform(0.0, 2.0, count).astype(np.dtype(dtype).newbyteorder("<"))
    elif dtype == "bool":
        array = rng.integers(0, 2, count, dtype=np.uint8)
    elif dtype == "uint8":
        array = rng.integers(0, 256, count, dtype=np.uint8)
    else:
        array = rng.integers(0, 4, count).astype(np.dtype(dtype).newbyteorder("<"))  # small ids, like id maps
    return array.tobytes()


def _size(draw, letter: str, sizes: dict[str, int]) -> int:
    if letter.isdigit():
        return int(letter)
    if letter in ("H", "W") and "H" not in sizes:
        sizes["H"], sizes["W"] = draw(st.sampled_from(FRAME_SIZES))
    if letter not in sizes:
        sizes[letter] = draw(st.sampled_from(COUNTS))
    return sizes[letter]


def _tensor(draw, name: str, layout: list[str], dtype: str, sizes: dict[str, int], perturb: bool) -> dict:
    kind = draw(st.sampled_from(["documented", "documented", "one_off", "dtype", "overflowing"])) if perturb \
        else "documented"
    if kind == "overflowing":
        return {"dtype": dtype, "shape": draw(st.sampled_from(OVERFLOWING)), "data": ""}
    shape = [_size(draw, letter, sizes) for letter in layout]
    if kind == "one_off" and shape:
        axis = draw(st.integers(0, len(shape) - 1))
        shape[axis] = draw(st.sampled_from([0, 1, 2, 5, 65]))
    if kind == "dtype":
        dtype = draw(st.sampled_from(["uint8", "int32", "float32", "bool", "int64"]))
    if int(np.prod(shape, dtype=object)) * np.dtype(dtype).itemsize > MAX_BYTES:
        shape = [1 for _ in shape]
    return {"dtype": dtype, "shape": shape, "data": base64.b64encode(_values(draw, dtype, shape, name)).decode()}


def _png(draw) -> str:
    h, w = draw(st.sampled_from([(64, 64), (64, 64), (1, 1), (64, 32), (2, 2)]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return encode_png(rng.integers(0, 256, (h, w, 3), dtype=np.uint8))


def _plans(draw, sizes: dict[str, int]) -> list:
    k, t = draw(st.integers(1, 3)), sizes.setdefault("T", draw(st.integers(1, 6)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return rng.uniform(ACTION_LOW, ACTION_HIGH, (k, t, 4)).round(3).tolist()


def reshape(draw, body: typing.Any, model: type[BaseModel], sizes: dict[str, int]) -> typing.Any:
    """`body` (schemathesis' dict for `model`) with its tensors, images and plans rewritten (most draws)."""
    if not isinstance(body, dict) or not draw(st.integers(0, 4)):  # 1 in 5 bodies stay as generated
        return body
    body, perturb = dict(body), draw(st.booleans())
    for name, (layout, dtype) in _tensor_fields(model).items():
        if isinstance(body.get(name), dict):
            body[name] = _tensor(draw, name, layout, dtype, sizes, perturb)
    for name, nested in _nested_models(model).items():
        if isinstance(body.get(name), list):
            body[name] = [reshape(draw, item, nested, sizes) for item in body[name]]
    nested = body.get("instances")
    if "K" in sizes and "T" in sizes and isinstance(nested, list):  # K x T instance lists, as the frames
        sample = next((steps[0] for steps in nested if isinstance(steps, list) and steps), [])
        body["instances"] = [[sample] * sizes["T"] for _ in range(sizes["K"])]
    for name in ("observation", "overlay"):
        if isinstance(body.get(name), str):
            body[name] = _png(draw)
    if "plans" not in _tensor_fields(model):  # the robot's plans: K,T lists of actions
        if isinstance(body.get("plans"), list):
            body["plans"] = _plans(draw, sizes)
        if isinstance(body.get("safety_plan"), list):
            body["safety_plan"] = _plans(draw, {})[0]
    return body
