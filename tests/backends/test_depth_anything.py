"""The Depth Anything adapter on a fake model: inverse depth -> our depth, resizing, instance medians."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from shared.constants import IMAGE_SIZE
from shared.contracts import DepthRequest
from shared.settings import Settings
from shared.tensors import encode_array
from services.depth.backends import load_backend
from services.depth.backends.depth_anything import DepthAnythingDepth, disparity_to_depth
from services.depth.serving import DepthServing

torch = pytest.importorskip("torch")
S = IMAGE_SIZE


class FakeProcessor:
    """Resizes to 28x28 (DPT-style multiple of 14) and scales to [0,1]."""

    def __call__(self, images, return_tensors):
        x = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float() / 255
        return {"pixel_values": torch.nn.functional.interpolate(x, size=(28, 28), mode="bilinear")}


class FakeModel(torch.nn.Module):
    """predicted_depth: N,28,28 = the red channel (bright = near, like a disparity)."""

    class Out:
        def __init__(self, predicted_depth):
            self.predicted_depth = predicted_depth

    def forward(self, pixel_values):
        return self.Out(pixel_values[:, 0] * 10)


def test_disparity_to_depth_is_monotone_and_spans_near_far():
    disp = np.linspace(0, 5, 100, dtype=np.float32).reshape(1, 10, 10)
    depth = disparity_to_depth(disp, 0.8, 1.6)
    assert depth.dtype == np.float32 and depth.shape == disp.shape
    flat = depth.ravel()
    assert (np.diff(flat) <= 1e-7).all()                             # larger disparity -> nearer
    assert flat[0] == pytest.approx(1.6) and flat[-1] == pytest.approx(0.8)
    mid = (disp.ravel() - np.percentile(disp, 2)) / (np.percentile(disp, 98) - np.percentile(disp, 2))
    i = 50
    assert flat[i] == pytest.approx(1 / (1 / 1.6 + mid[i] * (1 / 0.8 - 1 / 1.6)), rel=1e-5)
    assert np.allclose(disparity_to_depth(np.ones((1, 4, 4)), 0.8, 1.6), 1 / (1 / 1.6 + 0.5 * (1 / 0.8 - 1 / 1.6)))
    with pytest.raises(ValueError):
        disparity_to_depth(disp, 1.6, 0.8)


def scene() -> tuple[np.ndarray, np.ndarray]:
    images = np.zeros((2, S, S, 3), np.uint8)
    images[:, :, :, 0] = 40                      # far background
    images[:, 10:30, 10:30, 0] = 250             # a near block
    id_map = np.zeros((2, S, S), np.int32)
    id_map[:, 12:28, 12:28] = 1
    id_map[:, 40:60, 40:60] = 2
    return images, id_map


def test_relative_backend_through_serving():
    backend = DepthAnythingDepth(FakeModel(), FakeProcessor(), near_m=0.8, far_m=1.6)
    images, id_map = scene()
    response = DepthServing(backend).estimate(DepthRequest(images=encode_array(images), id_maps=encode_array(id_map)))
    depth = response.depth.to_numpy("depth")
    assert depth.shape == (2, S, S) and response.backend == "depth_anything"
    per = {d.id: d.depth for d in response.instance_depth[0]}
    assert per[1] == pytest.approx(0.8, abs=0.1) and per[2] == pytest.approx(1.6, abs=0.1)   # near block, far floor
    assert per[1] < per[2]


def test_metric_models_pass_through():
    backend = DepthAnythingDepth(FakeModel(), FakeProcessor(), metric=True)
    images, _ = scene()
    depth = backend.estimate(images)
    assert depth[0, 20, 20] == pytest.approx(250 / 255 * 10, rel=0.05) and depth[0, 50, 50] == pytest.approx(40 / 255 * 10, rel=0.05)


def test_loading_needs_a_local_folder():
    with pytest.raises(FileNotFoundError, match="REOI_DEPTH_ANYTHING_PATH"):
        load_backend(Settings(depth_backend="depth_anything"))


@pytest.mark.skipif(not os.environ.get("REOI_TEST_DEPTH_ANYTHING_PATH"),
                    reason="REOI_TEST_DEPTH_ANYTHING_PATH (a local Depth Anything transformers folder) is not set")
def test_real_depth_anything():
    backend = load_backend(Settings(depth_backend="depth_anything", depth_anything_path=Path(os.environ["REOI_TEST_DEPTH_ANYTHING_PATH"])))
    images, _ = scene()
    depth = backend.estimate(images)
    assert depth.shape == (2, S, S) and depth.dtype == np.float32 and np.isfinite(depth).all()
    assert depth[0, 20, 20] <= depth[0, 50, 50] + 1e-6 or backend.metric
