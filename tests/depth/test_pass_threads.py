"""depth_pass_threads: one call's passes (depth_chunk_images) run side by side on several threads and give the depth
of one thread, bit for bit (the same passes: each pass's images are the same)."""

import threading

import numpy as np
import pytest

pytest.importorskip("torch")

from services.depth.backends.embedded import EmbeddedDepth  # noqa: E402
from shared.settings import Settings  # noqa: E402


@pytest.mark.parametrize("images", [64, 100, 20])  # 2 passes; 3 uneven ones; one pass (nothing to share)
def test_passes_side_by_side_give_the_depth_of_one_thread(images, monkeypatch):
    checkpoint = Settings().depth_checkpoint
    one, shared = EmbeddedDepth(checkpoint, chunk=32), EmbeddedDepth(checkpoint, chunk=32, pass_threads=2)
    rgb = np.random.default_rng(images).integers(0, 256, (images, one.image_size, one.image_size, 3), dtype=np.uint8)
    names = []
    predict = shared.net.predict
    monkeypatch.setattr(shared.net, "predict", lambda x: names.append(threading.current_thread().name) or predict(x))
    np.testing.assert_array_equal(one.estimate(rgb), shared.estimate(rgb))
    passes = max(1, images // 32)
    assert len(names) == passes
    assert sum(name.startswith("depth-passes") for name in names) == passes // 2

