"""Every process sets the thread pools of OpenBLAS and OpenCV (shared.native_threads), and the numbers do not
depend on them."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from fastapi import APIRouter

from shared.native_threads import set_native_threads
from shared.service import create_service_app
from shared.settings import Settings
from tests.polling import wait_for


@pytest.fixture
def restore_threads():
    before = cv2.getNumThreads()
    yield
    set_native_threads(before)


def test_it_sets_opencv_and_every_loaded_openblas(restore_threads):
    from threadpoolctl import threadpool_info

    libraries = [lib for lib in threadpool_info() if lib["internal_api"] == "openblas"]
    assert libraries                                    # numpy's own, at least
    counts = set_native_threads(1)
    assert counts["opencv"] == 1 == cv2.getNumThreads()
    assert len(counts) == 1 + len(libraries) and set(counts.values()) == {1}
    assert set(set_native_threads(2).values()) == {2}
    assert all(lib["num_threads"] == 2 for lib in threadpool_info() if lib["internal_api"] == "openblas")


def test_a_service_app_applies_the_setting_once_its_backend_has_loaded(restore_threads):
    from fastapi.testclient import TestClient

    class Backend:
        name, model = "fake", None

    def load(settings):
        assert cv2.getNumThreads() == 2   # not yet: a library the backend imports must be set too
        return Backend()

    set_native_threads(2)
    app = create_service_app("depth", Settings(native_threads=1), load, APIRouter())
    with TestClient(app):
        wait_for(lambda: app.state.backend is not None or app.state.load_error, 10, "the backend")
    assert app.state.load_error is None and cv2.getNumThreads() == 1


def test_numpy_and_opencv_give_the_same_numbers_at_one_and_two_threads(restore_threads):
    """OpenCV's blur is the same bit for bit. OpenBLAS may split a GEMM's sums differently by thread count on some
    CPUs (its Haswell kernels on an AVX-512 EPYC: 1 ulp in a few distances), so the novelty distances are compared
    to float32 precision, not bit for bit; the setting (one thread by default) holds for the process's life."""
    from services.world_model.novelty import nearest_distances

    rng = np.random.default_rng(0)
    queries, bank = rng.normal(size=(64, 48)).astype(np.float32), rng.normal(size=(8000, 48)).astype(np.float32)
    image = rng.integers(0, 256, (64, 256, 256), dtype=np.uint8)
    out = {}
    for threads in (2, 1):
        set_native_threads(threads)
        blurred = np.stack([cv2.GaussianBlur(frame, (5, 5), 0) for frame in image])
        out[threads] = (nearest_distances(queries, bank), blurred.tobytes())
    np.testing.assert_allclose(out[1][0], out[2][0], rtol=1e-6)
    assert out[1][1] == out[2][1]


def test_torchs_openmp_pool_is_left_alone(restore_threads):
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        set_native_threads(1)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
