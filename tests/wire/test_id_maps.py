"""Id maps on the wire: the narrowest dtype that holds their largest id, widened to int32 on arrival."""

from __future__ import annotations

import numpy as np
import pytest

from shared import wire
from shared.contracts import SegmentResponse
from shared.tensors import TensorDecodeError, encode_ids, expect_ids


@pytest.mark.parametrize(("top", "dtype"), [(0, "uint8"), (255, "uint8"), (256, "int16"), (32767, "int16"),
                                             (32768, "int32"), (2**31 - 1, "int32")])
def test_the_narrowest_dtype_that_holds_the_largest_id(top, dtype):
    ids = np.zeros((2, 4, 4), np.int64)
    ids[1, 2, 3] = top
    tensor = encode_ids(ids)
    assert tensor.dtype == dtype
    back = expect_ids(tensor.to_numpy(), "id_maps", (2, 4, 4))
    assert back.dtype == np.int32 and np.array_equal(back, ids)


def test_ids_that_no_id_map_holds_are_refused():
    with pytest.raises(ValueError, match=">= 0"):
        encode_ids(np.array([[0, -1]]))
    with pytest.raises(ValueError, match="does not fit int32"):
        encode_ids(np.array([[2**31]]))
    with pytest.raises(ValueError, match="integers"):
        encode_ids(np.zeros((2, 2), np.float32))


@pytest.mark.parametrize("dtype", ["int64", "float32", "bool"])
def test_an_id_map_of_another_dtype_is_a_decode_error_naming_the_field(dtype):
    with pytest.raises(TensorDecodeError, match="id_maps: expected dtype uint8\\|int16\\|int32"):
        expect_ids(np.zeros((2, 2), dtype), "id_maps", (2, 2))
    with pytest.raises(TensorDecodeError, match="id_maps: expected shape"):
        expect_ids(np.zeros((2, 3), np.uint8), "id_maps", (2, 2))


def test_a_segment_answer_of_few_ids_travels_in_a_quarter_of_int32s_bytes():
    ids = np.random.default_rng(0).integers(0, 12, (8, 64, 64))
    body = wire.encode(SegmentResponse(id_maps=encode_ids(ids), instances=[[] for _ in ids], backend="b"))
    assert len(body) < ids.size + 1024                       # one byte per pixel, plus the header
    back = wire.parse(body, SegmentResponse).id_maps.to_numpy()
    assert back.dtype == np.uint8 and np.array_equal(expect_ids(back, "id_maps", (8, 64, 64)), ids)
