"""Tensor shapes whose element count overflows int64 are a TensorDecodeError (a 422), never a 500."""

from __future__ import annotations

import numpy as np
import pytest

from shared.tensors import MAX_DIM, Tensor, TensorDecodeError, encode_array


@pytest.mark.parametrize("shape", [
    [2**32, 2**32],        # 2^64 elements: wrapped to 0 in int64, so empty data matched
    [2**70],               # OverflowError converting to a C long
    [1, 2**62, 8],         # 2^65 elements
    [0, MAX_DIM + 1],      # zero elements, but a dimension no array library can index
])
def test_overflowing_shapes_are_decode_errors(shape):
    with pytest.raises(TensorDecodeError) as error:
        Tensor(dtype="uint8", shape=shape, data="").to_numpy("frames")
    assert error.value.field == "frames"


def test_a_byte_count_mismatch_names_the_exact_need():
    need = MAX_DIM * MAX_DIM * 8 * 4  # > 2^64: exact in Python ints
    with pytest.raises(TensorDecodeError, match=f"needs {need}$"):
        Tensor(dtype="float32", shape=[MAX_DIM, MAX_DIM, 8], data="").to_numpy()


def test_empty_and_ordinary_arrays_still_decode():
    assert Tensor(dtype="uint8", shape=[0, 64], data="").to_numpy().shape == (0, 64)
    array = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    assert np.array_equal(encode_array(array).to_numpy(), array)
