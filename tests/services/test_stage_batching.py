"""The world-model and depth services batch concurrent requests through their app's Batcher (shared.batching)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from fastapi import HTTPException

from services.depth.serving import DepthServing, depth_batcher, estimate_together
from services.world_model.serving import WorldModelServing, rollout_batcher
from shared import deadlines
from shared.constants import IMAGE_SIZE
from shared.contracts import DepthRequest, RolloutRequest
from shared.settings import Settings
from shared.tensors import encode_array

from tests.services.test_world_model_service import FakeWorldModel, plans


class FakeDepth:
    """Depth = the red channel / 100 + 1; records the batch sizes of its forward passes."""

    name, model = "fake", None

    def __init__(self):
        self.passes: list[int] = []

    def estimate(self, images):
        self.passes.append(len(images))
        return (images[..., 0].astype(np.float32) / 100 + 1).astype(np.float32)


def images(n: int, value: int) -> np.ndarray:
    return np.full((n, IMAGE_SIZE, IMAGE_SIZE, 3), value, np.uint8)


def in_threads(*calls):
    results = [None] * len(calls)

    def run(i, call):
        try:
            results[i] = call()
        except BaseException as exc:  # noqa: BLE001 - the test looks at it
            results[i] = exc

    threads = [threading.Thread(target=run, args=(i, c)) for i, c in enumerate(calls)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    return results


def test_depth_requests_share_one_forward_pass():
    backend = FakeDepth()
    settings = Settings(depth_max_batch=36, depth_max_wait_ms=30_000)  # the batch closes once both are in
    serving = DepthServing(backend, max_images=64, batcher=depth_batcher(settings))
    a, b = in_threads(lambda: serving.estimate(DepthRequest(images=encode_array(images(16, 100)))),
                      lambda: serving.estimate(DepthRequest(images=encode_array(images(20, 200)))))
    assert backend.passes == [36]
    np.testing.assert_array_equal(a.depth.to_numpy(), np.full((16, IMAGE_SIZE, IMAGE_SIZE), 2.0, np.float32))
    np.testing.assert_array_equal(b.depth.to_numpy(), np.full((20, IMAGE_SIZE, IMAGE_SIZE), 3.0, np.float32))


def test_small_requests_run_alone():
    backend = FakeDepth()
    serving = DepthServing(backend, max_images=64, batcher=depth_batcher(Settings(depth_max_wait_ms=1)))
    in_threads(lambda: serving.estimate(DepthRequest(images=encode_array(images(1, 100)))),
               lambda: serving.estimate(DepthRequest(images=encode_array(images(20, 200)))))
    assert sorted(backend.passes) == [1, 20]
    rollouts = FakeWorldModel()
    batcher = rollout_batcher(Settings(world_model_max_wait_ms=1))
    roll = WorldModelServing(rollouts, max_frames=1000, batcher=batcher)
    in_threads(*[lambda k=k: roll.rollout(RolloutRequest(observations=encode_array(images(1, 50)),
                                                         plans=encode_array(plans(k, 2)))) for k in (1, 8)])
    assert batcher.batches == 2 and sorted(rollouts.batches) == [1, 8]


def test_estimate_together_splits_rows_back():
    backend = FakeDepth()
    out = estimate_together([(backend, images(1, 0)), (backend, images(2, 100))])
    assert [o.shape[0] for o in out] == [1, 2] and out[1][0, 0, 0] == 2.0 and backend.passes == [3]


def test_rollouts_share_a_batch_and_expired_ones_answer_503():
    backend = FakeWorldModel()
    batcher = rollout_batcher(Settings(world_model_max_batch=17, world_model_max_wait_ms=30_000))
    serving = WorldModelServing(backend, max_frames=1000, batcher=batcher)

    def roll(k):
        return serving.rollout(RolloutRequest(observations=encode_array(images(1, 50)), plans=encode_array(plans(k, 2))))

    a, b = in_threads(lambda: roll(8), lambda: roll(9))
    assert a.frames.to_numpy().shape[0] == 8 and b.frames.to_numpy().shape[0] == 9
    assert batcher.batches == 1 and sorted(batcher.last_batch_sizes) == [8, 9]

    tokens = deadlines.start(0)
    try:
        with pytest.raises(HTTPException) as caught:
            WorldModelServing(backend, max_frames=1000, batcher=rollout_batcher(Settings())).rollout(
                RolloutRequest(observations=encode_array(images(1, 50)), plans=encode_array(plans(1, 2))))
    finally:
        deadlines.reset(tokens)
    assert caught.value.status_code == 503 and "deadline" in caught.value.detail


def test_both_apps_batch():
    from services.depth.app import create_app as depth_app
    from services.world_model.app import create_app as world_model_app

    settings = Settings(world_model_max_batch=7, depth_max_batch=9)
    assert world_model_app(settings).state.batcher.max_size == 7
    assert depth_app(settings).state.batcher.max_size == 9
