import numpy as np
import pytest

from shared.metrics import PSNR_CAP, by_step, psnr, ssim


def test_metrics_identical_and_noisy():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (2, 3, 32, 32, 3), dtype=np.uint8)
    assert ssim(a, a).shape == (2, 3) and np.allclose(ssim(a, a), 1.0)
    assert np.all(psnr(a, a) == PSNR_CAP)
    noisy = np.clip(a.astype(int) + rng.integers(-30, 31, a.shape), 0, 255).astype(np.uint8)
    assert np.all(ssim(noisy, a) < 1.0) and np.all(psnr(noisy, a) < 30)
    assert len(by_step(ssim(noisy, a))) == 3


def test_metrics_shape_mismatch():
    with pytest.raises(ValueError):
        ssim(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8))
