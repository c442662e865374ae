"""world_model_alone_threads: a large rollout batch (world_model_alone_min_frames) with nothing else waiting runs on
more intra-op threads."""

from __future__ import annotations

import contextlib
import threading

import numpy as np
import pytest

from services.world_model.serving import WorldModelServing, rollout_batcher
from shared.contracts import RolloutRequest
from shared.settings import Settings
from shared.tensors import encode_array

from tests.polling import wait_for
from tests.services.test_world_model_service import FakeWorldModel, frames, plans


class ThreadedFake(FakeWorldModel):
    def __init__(self):
        super().__init__()
        self.threads: list[int] = []

    @contextlib.contextmanager
    def intra_op_threads(self, n):
        self.threads.append(n)
        yield


def _roll(backend, settings: Settings, b: int) -> None:
    serving = WorldModelServing(backend, max_frames=1000, batcher=rollout_batcher(settings))
    serving.rollout(RolloutRequest(observations=encode_array(frames(1)), plans=encode_array(plans(b, 2))))


def test_a_large_batch_alone_gets_the_threads_a_small_one_does_not():
    backend = ThreadedFake()
    settings = Settings(world_model_alone_threads=2, world_model_alone_min_frames=16, world_model_max_wait_ms=0)
    _roll(backend, settings, 8)   # 8 plans x 2 steps: 16 frames
    _roll(backend, settings, 7)
    assert backend.threads == [2] and backend.batches == [8, 7]


def test_the_default_gives_two_threads_to_a_k32_t32_chunk_not_to_k8_t8():
    backend = ThreadedFake()
    settings = Settings(world_model_max_wait_ms=0, torch_threads=1, world_model_torch_threads=None)
    for steps in (32, 8):
        serving = WorldModelServing(backend, max_frames=1000, batcher=rollout_batcher(settings))
        serving.rollout(RolloutRequest(observations=encode_array(frames(1)), plans=encode_array(plans(8, steps))))
    assert backend.threads == [2] and backend.batches == [8, 8]


class GatedFake(ThreadedFake):
    """Its first rollout waits for `gate`, so that later requests queue behind it; only plans of as many steps
    share a batch."""

    def __init__(self):
        super().__init__()
        self.gate, self.started = threading.Event(), threading.Event()

    def rollout(self, observations, plans, proprio):
        if not self.batches:
            self.started.set()
            assert self.gate.wait(10), "the test never opened the gate"
        return super().rollout(observations, plans, proprio)

    def batch_key(self, observations, plans, proprio):
        return plans.shape[1]


def test_a_large_batch_with_a_request_waiting_keeps_the_process_threads():
    backend = GatedFake()
    serving = WorldModelServing(backend, max_frames=1000, batcher=rollout_batcher(
        Settings(world_model_alone_threads=2, world_model_alone_min_frames=16, world_model_max_wait_ms=0, torch_threads=1,
                 world_model_torch_threads=None)))
    calls = [threading.Thread(target=serving.rollout, args=(RolloutRequest(
        observations=encode_array(frames(1)), plans=encode_array(plans(b, t))),)) for b, t in ((7, 2), (8, 2), (9, 3))]
    calls[0].start()
    assert backend.started.wait(10)
    for n, call in enumerate(calls[1:], 1):  # queued behind the gated batch, in order: 8 plans, then 9
        call.start()
        wait_for(lambda: serving.batcher.queued == n, 10, f"{n} queued requests")
    backend.gate.set()
    for call in calls:
        call.join(10)
    # 7 plans x 2 steps: too small; 8 x 2: the 9-plan request (other steps: another batch) waits behind it;
    # 9 x 3: nothing waits
    assert backend.batches == [7, 8, 9] and backend.threads == [2]


@pytest.mark.parametrize("settings", [
    {"world_model_alone_threads": None}, {"world_model_alone_threads": 1},
    {"world_model_torch_threads": 2}, {"torch_threads": 4},
])
def test_no_more_than_the_process_has_changes_nothing(settings):
    backend = ThreadedFake()
    _roll(backend, Settings(world_model_max_wait_ms=0, world_model_alone_min_frames=16, **settings), 8)
    assert backend.threads == [] and backend.batches == [8]


@pytest.mark.slow
def test_the_embedded_frames_are_the_same_at_one_and_two_threads():
    import torch

    from reoi.demo import make_scene
    from services.world_model.backends.embedded import EmbeddedWorldModel

    backend = EmbeddedWorldModel.from_settings(Settings())
    scene = make_scene(plans=8, steps=3)
    proprio = np.asarray(scene.proprio, np.float32)
    one = backend.rollout(scene.observation[None], scene.plans, proprio)["frames"]
    before = torch.get_num_threads()
    with backend.intra_op_threads(2):
        assert torch.get_num_threads() == 2
        two = backend.rollout(scene.observation[None], scene.plans, proprio)["frames"]
    assert torch.get_num_threads() == before and np.array_equal(one, two)
