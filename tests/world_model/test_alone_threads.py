"""world_model_alone_threads: a large rollout batch with nothing else waiting runs on more intra-op threads."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from services.world_model.serving import WorldModelServing, rollout_batcher
from shared.contracts import RolloutRequest
from shared.settings import Settings
from shared.tensors import encode_array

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
    _roll(backend, Settings(world_model_alone_threads=2, world_model_max_wait_ms=0), 8)
    _roll(backend, Settings(world_model_alone_threads=2, world_model_max_wait_ms=0), 7)
    assert backend.threads == [2] and backend.batches == [8, 7]


def test_the_default_gives_a_lone_large_batch_two_threads():
    backend = ThreadedFake()
    _roll(backend, Settings(world_model_max_wait_ms=0, torch_threads=1, world_model_torch_threads=None), 8)
    assert backend.threads == [2] and backend.batches == [8]


@pytest.mark.parametrize("settings", [
    {"world_model_alone_threads": None}, {"world_model_alone_threads": 1},
    {"world_model_torch_threads": 2}, {"torch_threads": 4},
])
def test_no_more_than_the_process_has_changes_nothing(settings):
    backend = ThreadedFake()
    _roll(backend, Settings(world_model_max_wait_ms=0, **settings), 8)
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
