"""The shipped checkpoint's error on a handful of fresh simulator renders (seeds no test or training uses).

Bounds are loose multiples of the figures in services/depth/README.md (measured on 360 frames per
distractor file), so a handful of frames cannot flake them, while a broken or untrained checkpoint
(MAE ~0.3 m, order ~50 %) fails.
"""

import numpy as np
import pytest

from services.depth.backends.embedded import EmbeddedDepth
from services.depth.evaluate import order_accuracy, render_eval
from shared.settings import Settings
from sim.distractor_spec import ALT_FILE, DEFAULT_FILE, HOLDOUT_FILE
from sim.scene import FIRST_DISTRACTOR_ID

MAX_MAE_M = 0.05             # all pixels
MAX_DISTRACTOR_ABSREL = 0.08
MIN_ORDER_ACCURACY = 0.8     # robot vs distractor pixels where they overlap


@pytest.fixture(scope="module")
def backend():
    return EmbeddedDepth(Settings().depth_checkpoint, threads=1)


@pytest.mark.parametrize("path", [DEFAULT_FILE, ALT_FILE, HOLDOUT_FILE], ids=["default", "alt", "holdout"])
def test_error_on_fresh_renders(backend, path):
    a, b, c = (f.arrays() for f in render_eval(path, n_scenes=4, poses=3, seed=424_242))
    (rgb_a, d_a, i_a), (rgb_b, d_b, i_b), (rgb_c, d_c, i_c) = a, b, c
    est = backend.estimate(rgb_b)
    assert est.shape == d_b.shape and np.isfinite(est).all()
    assert np.abs(est - d_b).mean() < MAX_MAE_M
    objects = i_b >= FIRST_DISTRACTOR_ID
    assert (np.abs(est - d_b)[objects] / d_b[objects]).mean() < MAX_DISTRACTOR_ABSREL
    order = order_accuracy(backend.estimate(rgb_a), backend.estimate(rgb_c), d_a, d_c, i_a, i_c)
    assert order["background"]["accuracy"] > MIN_ORDER_ACCURACY
    if order["robot"]["pixels"] >= 50:
        assert order["robot"]["accuracy"] > MIN_ORDER_ACCURACY
