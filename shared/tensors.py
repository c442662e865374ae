"""Array and image codecs for the wire.

Internal hops carry arrays as `Tensor`: raw little-endian bytes (base64) with dtype and shape,
validated on decode (length must equal prod(shape) * itemsize, computed in Python ints so no shape
overflows; each dimension at most MAX_DIM). The robot-facing API also accepts PNG/JPEG images as
base64 strings (`decode_image`).

A Tensor made by `encode_array` (or read from a binary body, `shared.wire`) holds its array, not base64:
the base64 is written only when the Tensor is dumped as JSON, and `to_numpy` hands the array back
without a copy. Do not write to an array after encoding it.
"""

from __future__ import annotations

import base64
import binascii
import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, Field, PrivateAttr, SerializationInfo, model_serializer

# Largest dimension a Tensor may declare: numpy and OpenCV index with C longs and ints, and no array
# of this system comes near it (a larger one is a 422, even with zero elements).
MAX_DIM = 2**31 - 1

DType = Literal["uint8", "int16", "int32", "int64", "float16", "float32", "bool"]


class TensorDecodeError(ValueError):
    """An array or image on the wire could not be decoded; `field` names where it came from."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


# Key of the serialization context that `shared.wire` passes: a Tensor dumped with it becomes a reference
# to a buffer of the binary body (`{"dtype", "shape", "buffer": [offset, length]}`) instead of base64.
BUFFERS_CONTEXT = "reoi_buffers"


def byte_count(shape: list[int], dtype: str) -> int:
    """Bytes an array of `shape` and `dtype` holds (Python ints: no overflow for any declared shape)."""
    return math.prod(shape) * np.dtype(dtype).itemsize


class Tensor(BaseModel):
    """An n-d array: `data` is base64 of the C-order little-endian bytes."""

    dtype: DType = Field(description="element type of the array")
    shape: list[int] = Field(max_length=8, description="dimensions in elements, outermost first (at most 8)")
    data: str = Field(description="base64 of the array's C-order little-endian bytes")
    _array: np.ndarray | None = PrivateAttr(None)  # the array itself (encode_array, or a view of a binary body)

    @classmethod
    def holding(cls, array: np.ndarray, dtype: str) -> "Tensor":
        """A Tensor of `array` (C-contiguous, of `dtype`), without base64 (`data` stays empty until dumped)."""
        tensor = cls(dtype=dtype, shape=list(array.shape), data="")
        tensor._array = array
        return tensor

    def raw_bytes(self) -> memoryview:
        """The C-order little-endian bytes (a view where the array is already little-endian)."""
        if self._array is None:
            return memoryview(base64.b64decode(self.data))
        little = self._array.astype(self._array.dtype.newbyteorder("<"), copy=False)
        return memoryview(np.ascontiguousarray(little).reshape(-1).view(np.uint8))

    @model_serializer(mode="wrap")
    def _serialize(self, handler: Any, info: SerializationInfo):  # no return annotation: it would be the schema
        buffers = info.context.get(BUFFERS_CONTEXT) if isinstance(info.context, dict) else None
        if buffers is not None:
            return {"dtype": self.dtype, "shape": list(self.shape), "buffer": buffers(self.raw_bytes())}
        out = handler(self)
        if self._array is not None and isinstance(out, dict) and "data" in out:  # (unless excluded)
            out["data"] = base64.b64encode(self.raw_bytes()).decode("ascii")
        return out

    def __eq__(self, other: object) -> bool:
        """Same dtype, shape and bytes, however each side holds them (base64 or an array)."""
        if not isinstance(other, Tensor):
            return NotImplemented
        if (self.dtype, self.shape) != (other.dtype, other.shape):
            return False
        if self._array is None and other._array is None:
            return self.data == other.data
        return bytes(self.raw_bytes()) == bytes(other.raw_bytes())

    def to_numpy(self, field: str = "tensor") -> np.ndarray:
        if any(s < 0 for s in self.shape):
            raise TensorDecodeError(field, f"negative dimension in shape {self.shape}")
        if any(s > MAX_DIM for s in self.shape):
            raise TensorDecodeError(field, f"dimension larger than {MAX_DIM} in shape {self.shape}")
        if self._array is not None:
            if list(self._array.shape) != list(self.shape) or self._array.dtype != np.dtype(self.dtype):
                raise TensorDecodeError(field, f"array of shape {self._array.shape} and dtype {self._array.dtype} "
                                        f"does not match shape {self.shape} of {self.dtype}")
            view = self._array.view()
            view.flags.writeable = False  # as an array decoded from bytes: the receiver never writes the sender's
            return view
        try:
            raw = base64.b64decode(self.data, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise TensorDecodeError(field, f"data is not valid base64 ({exc})") from None
        dtype = np.dtype(self.dtype).newbyteorder("<")
        expected = byte_count(self.shape, self.dtype)
        if len(raw) != expected:
            raise TensorDecodeError(
                field, f"data has {len(raw)} bytes, shape {self.shape} of {self.dtype} needs {expected}"
            )
        return np.frombuffer(raw, dtype=dtype).reshape(self.shape).astype(dtype.newbyteorder("="), copy=False)


def encode_array(array: np.ndarray) -> Tensor:
    """numpy array -> Tensor (dtype must be one of `DType`); the Tensor holds the array (no copy, no base64 yet)."""
    array = np.ascontiguousarray(array)
    name = "bool" if array.dtype == np.bool_ else array.dtype.name
    return Tensor.holding(array.astype(array.dtype.newbyteorder("="), copy=False), name)


# Instance-id maps (0 = background, ids >= 1) travel in the narrowest of these that holds their largest id:
# a scene of fewer than 256 instances costs a quarter of int32's bytes on every hop. Receivers accept any of
# them and compute in int32 (`expect_ids`).
ID_DTYPES = ("uint8", "int16", "int32")
ID_DTYPES_DOC = "uint8, int16 or int32 (the narrowest that holds the largest id)"
ID_WIRE_DTYPES = "|".join(ID_DTYPES)  # TensorInfo.datatype of an id map


def encode_ids(ids: np.ndarray) -> Tensor:
    """An id map (any integer dtype, ids >= 0) -> Tensor of the narrowest ID_DTYPES dtype that holds its largest
    id; ValueError for a negative id or one beyond int32."""
    ids = np.asarray(ids)
    if ids.dtype.kind not in "iu":
        raise ValueError(f"id maps are integers, got {ids.dtype}")
    top = int(ids.max(initial=0))
    if ids.size and int(ids.min()) < 0:
        raise ValueError(f"id maps hold ids >= 0, got {int(ids.min())}")
    for name in ID_DTYPES:
        if top <= np.iinfo(name).max:
            return encode_array(ids.astype(name, copy=False))
    raise ValueError(f"id {top} does not fit int32")


def expect_ids(array: np.ndarray, field: str, shape: tuple) -> np.ndarray:
    """An id map received as any of ID_DTYPES, checked against `shape` -> int32 (a copy only when narrower);
    another dtype is a TensorDecodeError naming `field`."""
    if array.dtype.name not in ID_DTYPES:
        raise TensorDecodeError(field, f"expected dtype {ID_WIRE_DTYPES}, got {array.dtype}")
    return expect_shape(array, field, shape).astype(np.int32, copy=False)


def expect_shape(array: np.ndarray, field: str, shape: tuple, dtype: str | None = None) -> np.ndarray:
    """Check `array` against `shape` (None = any size) and `dtype`; raise TensorDecodeError naming `field`."""
    if dtype is not None and array.dtype != np.dtype(dtype):
        raise TensorDecodeError(field, f"expected dtype {dtype}, got {array.dtype}")
    if array.ndim != len(shape) or any(e is not None and e != s for e, s in zip(shape, array.shape)):
        want = ",".join("*" if s is None else str(s) for s in shape)
        raise TensorDecodeError(field, f"expected shape ({want}), got {tuple(array.shape)}")
    return array


def encode_png(rgb: np.ndarray) -> str:
    """rgb: H,W,3 uint8 -> base64 PNG string."""
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - cv2 only fails on invalid arrays
        raise ValueError("PNG encoding failed")
    return base64.b64encode(buf.tobytes()).decode("ascii")


def warm_image_codecs() -> None:
    """Import cv2 and Pillow's PNG/JPEG plugins now: a first import inside a request holds the GIL for
    ~0.2 s, which stalls the event loop even from a worker thread."""
    import cv2  # noqa: F401
    from PIL import Image

    Image.preinit()


def image_size(raw: bytes, field: str = "image") -> tuple[int, int]:
    """(width, height) that a PNG/JPEG's header declares, read without decoding the pixels (Pillow opens
    lazily); anything else is a TensorDecodeError naming `field`."""
    import io
    import warnings

    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(raw), formats=("PNG", "JPEG")) as image:
                return image.size
    except Image.DecompressionBombError as exc:  # Pillow's own guard, far above any cap of ours
        raise TensorDecodeError(field, f"image header declares too many pixels: {str(exc).split(' exceeds')[0]}") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        raise TensorDecodeError(field, "not a decodable PNG or JPEG image") from None


def decode_image(data: str, field: str = "image", max_pixels: int | None = None) -> np.ndarray:
    """base64 PNG/JPEG (optionally a data URL) -> rgb: H,W,3 uint8. With `max_pixels`, the header's
    width x height is checked first: a bomb is refused before a byte of it is decompressed."""
    import cv2

    if data.startswith("data:"):
        data = data.split(",", 1)[-1]
    try:
        raw = base64.b64decode(data, validate=True)
    except (binascii.Error, ValueError):
        raise TensorDecodeError(field, "not valid base64") from None
    if max_pixels is not None:
        width, height = image_size(raw, field)
        if width * height > max_pixels:
            raise TensorDecodeError(field, f"image header declares {width}x{height} pixels, more than the limit of "
                                    f"{max_pixels} (REOI_MAX_IMAGE_PIXELS)")
    image = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise TensorDecodeError(field, "not a decodable PNG or JPEG image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
