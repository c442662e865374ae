"""world_model_row_threads: a batch's plans rolled out in parts on several threads answer as the whole batch, bit for
bit; where a CPU's kernels would not give that, the backend finds out on load and does not split."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from services.world_model.backends.row_split import part_requests, row_parts
from services.world_model.serving import WorldModelServing, rollout_batcher
from shared.contracts import RolloutRequest
from shared.settings import Settings
from shared.tensors import encode_array
from tests.world_model.test_alone_threads import ThreadedFake
from tests.services.test_world_model_service import frames, plans

torch = pytest.importorskip("torch")

from services.world_model.backends.embedded import EmbeddedWorldModel  # noqa: E402
from tests.world_model.test_batched_rollout import request  # noqa: E402


@pytest.mark.parametrize("sizes, steps, threads, parts", [
    ([8], 8, 2, [(0, 4), (4, 8)]),
    ([9], 8, 2, [(0, 5), (5, 9)]),
    ([32], 32, 4, [(0, 8), (8, 16), (16, 24), (24, 32)]),
    ([8], 2, 2, [(0, 8)]),          # 4 plans x 2 steps = 8 frames: under MIN_FRAMES
    ([7], 8, 2, [(0, 7)]),          # a part would have 3 plans: under MIN_PLANS
    ([8], 8, 1, [(0, 8)]),          # one thread: not split
    ([8, 8], 8, 2, [(0, 8), (8, 16)]),
    ([8, 9, 8], 8, 2, [(0, 8), (8, 25)]),   # several requests: cut between them only
    ([16], 8, 3, [(0, 6), (6, 11), (11, 16)]),
])
def test_row_parts(sizes, steps, threads, parts):
    assert row_parts(sizes, steps, threads) == parts


def test_a_piece_of_a_request_counts_its_sub_steps_over_the_whole_request():
    a, b = np.zeros((4, 2, 4), np.float32), np.ones((6, 2, 4), np.float32)
    whole_of_b = np.full((12, 2, 4), 2, np.float32)  # b is itself rows of a larger request
    pieces, counts = part_requests([("oa", a, None), ("ob", b, None)], [None, whole_of_b], 2, 7)
    assert [len(p[1]) for p in pieces] == [2, 3] and counts[0] is a and counts[1] is whole_of_b
    pieces, counts = part_requests([("oa", a, None), ("ob", b, None)], [None, None], 0, 4)
    assert len(pieces) == 1 and counts == [None]  # the whole request: as unsplit


@pytest.fixture(scope="module")
def backends():
    checkpoint = Settings().world_model_checkpoint
    return (EmbeddedWorldModel(checkpoint, substep_m=0.12),
            EmbeddedWorldModel(checkpoint, substep_m=0.12, row_threads=2))


def test_a_batch_in_parts_answers_as_the_whole_batch(backends, monkeypatch):
    one, split = backends
    if split.row_threads == 1:
        pytest.skip("this CPU's kernels give parts other rows than the whole batch: the backend does not split")
    threads = []
    rows = split._roll_out_rows
    monkeypatch.setattr(split, "_roll_out_rows", lambda *a: threads.append(threading.current_thread().name) or rows(*a))
    for reqs in ([request(1, 8, 8, 0.2)], [request(2, 9, 4, 0.03)], [request(1, 8, 4, 0.03), request(2, 9, 4, 0.2)]):
        threads.clear()
        whole, parts = one.rollout_batch(reqs), split.rollout_batch(reqs)
        assert len(threads) == 2 and any(name.startswith("rollout-rows") for name in threads)
        for a, b in zip(whole, parts):
            for key in ("frames", "latents", "obs_latent"):
                np.testing.assert_array_equal(a[key], b[key])


def test_without_proprio_a_batch_stays_whole(backends, monkeypatch):
    _, split = backends
    calls = []
    rows = split._roll_out_rows
    monkeypatch.setattr(split, "_roll_out_rows", lambda *a: calls.append(1) or rows(*a))
    obs, plan, _ = request(3, 8, 8, 0.03)
    split.rollout_batch([(obs, plan, None)])
    assert calls == [1]


def test_a_cpu_whose_parts_differ_is_found_on_load(backends, monkeypatch):
    _, split = backends
    real = split.runtime.rollout_numpy

    def rounding_by_batch(observations, plans, *args, **kwargs):
        out = real(observations, plans, *args, **kwargs)
        if len(plans) < 8:  # as a CPU whose kernels round smaller batches otherwise would
            out["latents"] = out["latents"] + np.float32(1e-6)
        return out

    monkeypatch.setattr(split.runtime, "rollout_numpy", rounding_by_batch)
    monkeypatch.setattr(split, "row_threads", 2)
    assert not split.row_split_ok()


def test_a_backend_that_splits_batches_gets_no_intra_op_threads():
    backend = ThreadedFake()
    backend.row_threads = 2
    settings = Settings(world_model_alone_threads=2, world_model_alone_min_frames=16, world_model_max_wait_ms=0,
                        torch_threads=1, world_model_torch_threads=None)
    serving = WorldModelServing(backend, max_frames=1000, batcher=rollout_batcher(settings))
    serving.rollout(RolloutRequest(observations=encode_array(frames(1)), plans=encode_array(plans(8, 2))))
    assert backend.threads == [] and backend.batches == [8]
