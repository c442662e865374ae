"""The pipelined predict (gateway.pipeline): chunks of plans give the unchunked path's frames, id maps, depth,
instances, verdicts and selection bit for bit, on the shipped backends in process (gateway.local.LocalStages)."""

import asyncio

import numpy as np
import pytest

from gateway.flow import ReoiFlow
from gateway.local import LocalStages
from gateway.pipeline import plan_chunks
from reoi.demo import make_scene
from shared.contracts import RolloutRequest, SelectRequest
from shared.settings import Settings
from shared.tensors import encode_array


def test_plan_chunks_are_even_and_never_below_the_stable_batch_sizes():
    assert plan_chunks(32, 32, 8) == [(0, 8), (8, 16), (16, 24), (24, 32)]
    assert plan_chunks(20, 8, 8) == [(0, 10), (10, 20)]
    assert plan_chunks(15, 8, 8) == [(0, 15)]            # two chunks would be under 8 plans
    assert plan_chunks(32, 1, 8) == [(0, 16), (16, 32)]  # 8 plans x 1 step is under 16 depth frames
    assert plan_chunks(32, 32, 4) == plan_chunks(32, 32, 8)
    assert plan_chunks(32, 32, 0) == [(0, 32)] and plan_chunks(8, 8, 8) == [(0, 8)]


class Recording:
    """Any Stages, remembering every request it passed on."""

    def __init__(self, stages):
        self.stages, self.seen = stages, []

    def __getattr__(self, name):
        operation = getattr(self.stages, name)

        async def call(request):
            self.seen.append((name, request))
            return await operation(request)
        return call

    def last(self, name):
        return [r for n, r in self.seen if n == name][-1]


@pytest.fixture(scope="module")
def local():
    return LocalStages(Settings())


def _select(local, body: dict, chunk: int):
    stages = Recording(local)
    answer = asyncio.run(ReoiFlow(stages, Settings(gateway_plan_chunk=chunk)).select(SelectRequest(**body)))
    return answer, stages


@pytest.mark.slow
@pytest.mark.parametrize("plans, steps, mode", [(20, 6, "reoi"), (24, 4, "direct"), (16, 3, "trust_region")])
def test_chunked_equals_unchunked(local, plans, steps, mode):
    scene = make_scene(plans=plans, steps=steps)
    scene.plans[8:] = scene.plans[8:, :1]  # short moves after the chunk boundary: a chunk's own sub-steps would differ
    body = scene.select_body(mode=mode)
    whole, one = _select(local, body, 0)
    chunked, many = _select(local, body, 8)
    rollouts = [r for n, r in many.seen if n == "rollout" and r.rows is not None]
    assert len(rollouts) == len(plan_chunks(plans, steps, 8)) >= 2, "the plans went in chunks"
    if mode == "reoi":
        assert whole.distractors and chunked.distractors == whole.distractors, "a scene with a reinserted distractor"
    a, b = one.last("verify"), many.last("verify")
    for field in ("frames", "id_maps", "depth"):
        assert np.array_equal(getattr(a, field).to_numpy(), getattr(b, field).to_numpy()), field
    assert a.instances == b.instances and a.static_layers == b.static_layers
    assert chunked.decision == whole.decision and chunked.selected == whole.selected
    assert [v.model_dump() for v in chunked.plans] == [v.model_dump() for v in whole.plans]
    assert {"predict", "rollout_plans", "segment_frames", "depth_frames"} <= set(chunked.timings_ms)


@pytest.mark.slow
def test_rows_count_the_substeps_over_the_whole_request(local):
    """A chunk rolled out alone gets the sub-steps of its own longest moves, unlike the whole request's rows:
    the reason RolloutRequest.rows carries all plans (else the equality above could not fail)."""
    scene = make_scene(plans=16, steps=6)
    scene.plans[8:] = scene.plans[8:, :1]  # plans 8..15 hold still after their first step: fewer sub-steps alone
    serving = local.servings["world_model"]
    ask = dict(observations=encode_array(scene.observation[None]), proprio=scene.proprio)
    whole = serving.rollout(RolloutRequest(**ask, plans=encode_array(scene.plans))).frames.to_numpy()
    alone, rows = [], []
    for lo, hi in [(0, 8), (8, 16)]:
        alone.append(serving.rollout(RolloutRequest(**ask, plans=encode_array(scene.plans[lo:hi]))).frames.to_numpy())
        rows.append(serving.rollout(RolloutRequest(**ask, plans=encode_array(scene.plans), rows=[lo, hi])).frames.to_numpy())
    assert np.array_equal(np.concatenate(rows), whole)
    assert not np.array_equal(np.concatenate(alone), whole)


def test_without_proprio_the_plans_go_in_one_batch(local):
    """The world model then estimates the start per row, which is not bit-stable across batch sizes."""
    body = make_scene(plans=16, steps=2).select_body(mode="direct")
    body["proprio"] = None
    _, stages = _select(local, body, 8)
    (rollout,) = [r for n, r in stages.seen if n == "rollout"]
    assert rollout.rows is None and rollout.plans.shape[0] == 16


def test_rows_outside_the_plans_are_a_bad_input(local):
    from shared.service import BadInput

    scene = make_scene(plans=8, steps=2)
    with pytest.raises(BadInput) as err:
        local.servings["world_model"].rollout(RolloutRequest(
            observations=encode_array(scene.observation[None]), plans=encode_array(scene.plans), rows=[4, 9]))
    assert err.value.field == "rows"


def test_frame_statistics_flags_the_frames_numpy_std_flags():
    from gateway import checks

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (3, 4, 16, 16, 3), dtype=np.uint8)
    frames[1, 2] = 7                                   # blank
    frames[2, 0] = 255                                 # blank at the top of the range
    frames[2, 1, :, :8] = 100                          # std 0.5 = min_std: not blank (strictly below only)
    frames[2, 1, :, 8:] = 101
    with pytest.raises(checks.Implausible) as err:
        checks.frame_statistics("world_model", frames, "frames", 0.5)
    assert "2 of 12 frames are blank" in err.value.message
    flat = frames.reshape(12, -1)
    assert (flat.std(axis=1) < 0.5).sum() == 2
    first = frames[0]
    assert checks.frame_statistics("world_model", first, "frames", 0.5) is first


class FailingSegmentation:
    """Stages whose rollouts answer at once with textured frames and whose segmentation always fails."""

    def __init__(self):
        self.rollouts = 0

    async def rollout(self, request):
        from shared.contracts import RolloutResponse

        self.rollouts += 1
        await asyncio.sleep(0.05)   # a rollout takes a while: the failed chunk's task runs meanwhile
        lo, hi = request.rows
        t = request.plans.shape[1]
        frames = np.random.default_rng(0).integers(0, 255, (hi - lo, t, 8, 8, 3), dtype=np.uint8)
        return RolloutResponse(frames=encode_array(frames), model="fake@1")

    async def segment(self, request):
        raise RuntimeError("segmentation is down")

    async def depth(self, request):
        raise AssertionError("unreachable: the gather is cancelled with segmentation's failure")


def test_a_failed_chunk_ends_the_request_before_the_remaining_rollouts():
    from gateway.imagine import Run
    from gateway.pipeline import pipelined

    stages = FailingSegmentation()
    plans = np.zeros((32, 2, 4), np.float32)
    bounds = plan_chunks(32, 2, 8)
    with pytest.raises(RuntimeError, match="segmentation is down"):
        asyncio.run(pipelined(stages, Run(), Settings(), np.zeros((8, 8, 3), np.uint8), plans, [0.0] * 4, bounds, [],
                              False))
    assert len(bounds) == 4 and stages.rollouts < len(bounds)
