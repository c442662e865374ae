"""The ReOI flow against the synthetic FakeStages (no HTTP, no models)."""

import asyncio

import numpy as np
import pytest

from gateway.flow import ReoiFlow
from gateway.safety import default_safety_plan
from shared.contracts import SelectRequest
from shared.settings import Settings
from shared.tensors import TensorDecodeError, decode_image, encode_png
from tests.gateway.fakes import BOX, BOX_SLICE, GRIPPER, TABLE, FakeStages, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 3


def _select(stages: FakeStages, settings: dict | None = None, **fields):
    request = SelectRequest(observation=observation_png(), plans=PLANS, **fields)
    return asyncio.run(ReoiFlow(stages, Settings(distractor_frame_k=5, **(settings or {}))).select(request))


def test_reoi_finds_inpaints_and_reinserts_the_box():
    stages = FakeStages()
    answer = _select(stages, return_frames=True)
    assert answer.decision == "execute" and answer.selected == 0
    assert [d.mask_id for d in answer.distractors] == [1] and answer.distractors[0].bbox == [20, 20, 32, 32]
    for key in ("rollout_safety", "segment_obs", "depth_obs", "distractors", "inpaint", "rollout_plans",
                "segment_frames", "depth_frames", "composite", "verify", "total"):
        assert key in answer.timings_ms
    safety, plans = stages.requests("world_model")
    assert safety.plans.shape == [1, 5, 4] and plans.plans.shape == [1 * 3, 6, 4]
    inpainted = plans.observations.to_numpy()[0]
    assert (inpainted[BOX_SLICE] == TABLE).all(), "the plans are rolled out from the inpainted observation"
    verify = stages.requests("verifier")[-1]
    frames = verify.frames.to_numpy()
    assert frames.shape == (3, 6, 64, 64, 3)
    assert (frames[0, 0, 28:32, 20:32] == BOX).all(), "the box is composited back"
    assert (frames[0, 3, 22:28, 22:28] == GRIPPER).all(), "the gripper (depth 0.5) passes in front of the box"
    assert (verify.id_maps.to_numpy()[0, 0][BOX_SLICE] == 0).all(), "id maps are the pre-composite layers"
    (layer,) = verify.static_layers
    assert layer.id == 1 and layer.mask.to_numpy().sum() == 144
    assert np.allclose(layer.depth.to_numpy()[BOX_SLICE], 0.8)
    png = decode_image(answer.plans[0].frames[3])
    assert (png[22:28, 22:28] == GRIPPER).all() and len(answer.plans[0].frames) == 6


def test_gripper_behind_the_box_is_hidden():
    stages = FakeStages(gripper_depth=0.95)
    _select(stages)
    frames = stages.requests("verifier")[-1].frames.to_numpy()
    assert (frames[0, 3][BOX_SLICE] == BOX).all()


def test_no_distractor_verifies_the_direct_rollouts_with_the_observed_objects_as_obstacles():
    stages = FakeStages(box_vanishes=False)
    answer = _select(stages)
    assert answer.decision == "execute" and answer.distractors == []
    assert "inpaint" not in answer.timings_ms and not stages.requests("inpainting")
    verify = stages.requests("verifier")[-1]
    (obstacle,) = verify.static_layers                       # the unflagged box, from the observation
    assert obstacle.id == 1 and obstacle.mask.to_numpy().sum() == 144
    _select(stages := FakeStages(box_vanishes=False), settings={"reoi_observed_obstacles": False})
    assert stages.requests("verifier")[-1].static_layers == []


def test_direct_mode_skips_the_intervention():
    stages = FakeStages()
    answer = _select(stages, mode="direct")
    assert answer.decision == "execute" and answer.distractors == []
    assert len(stages.requests("world_model")) == 1 and set(answer.timings_ms) == {
        "rollout_plans", "segment_frames", "depth_frames", "verify", "total"}


def test_trust_region_mode_rejects_untrusted_plans():
    stages = FakeStages()
    request = SelectRequest(observation=observation_png(), plans=PLANS).model_copy(update={"mode": "trust_region"})
    answer = asyncio.run(ReoiFlow(stages, Settings()).select(request))
    assert stages.requests("world_model")[0].return_trust and answer.distractors == []
    assert answer.plans[0].status == "unsafe" and answer.plans[0].reason.startswith("outside trust region")
    assert answer.decision == "execute" and answer.selected == 1


@pytest.mark.parametrize("stage", ["world_model", "segmentation", "inpainting", "depth", "verifier"])
def test_any_failed_stage_escalates(stage):
    answer = _select(FakeStages(fail=stage))
    assert answer.decision == "escalate" and answer.selected is None
    assert all(p.status == "unsafe" and p.reason == f"stage {stage} failed" for p in answer.plans)
    assert answer.reason_code == "stage_failed" and {p.reason_code for p in answer.plans} == {"stage_failed"}
    assert len(answer.plans) == 3 and "total" in answer.timings_ms


def test_wrong_shaped_answer_escalates():
    class Short(FakeStages):
        async def depth(self, request):
            answer = await super().depth(request)
            from shared.tensors import encode_array
            return answer.model_copy(update={"depth": encode_array(answer.depth.to_numpy()[:, :10])})

    answer = _select(Short())
    assert answer.decision == "escalate"
    assert answer.plans[0].reason == "stage depth failed" and answer.reason_code == "stage_failed"


def test_verifier_approving_an_unsafe_plan_escalates():
    class Reckless(FakeStages):
        async def verify(self, request):
            answer = await super().verify(request)
            verdicts = [v.model_copy(update={"status": "unsafe"}) for v in answer.verdicts]
            return answer.model_copy(update={"verdicts": verdicts})

    answer = _select(Reckless())
    assert answer.decision == "escalate" and answer.plans[0].reason == "stage verifier answered implausibly"
    assert answer.reason_code == "implausible"


def test_gateway_bug_escalates_too():
    class Buggy(FakeStages):
        async def segment(self, request):
            raise KeyError("oops")

    answer = _select(Buggy())
    assert answer.decision == "escalate" and answer.reason_code == "gateway_error"
    assert answer.plans[0].reason == "gateway error" and "oops" not in answer.plans[0].reason


def test_bad_observation_is_a_decode_error():
    stages = FakeStages()
    with pytest.raises(TensorDecodeError) as err:
        asyncio.run(ReoiFlow(stages, Settings()).select(
            SelectRequest(observation=encode_png(np.zeros((32, 48, 3), np.uint8)), plans=PLANS)))
    assert err.value.field == "observation" and not stages.calls


def test_default_safety_plan_lifts_in_place():
    plan = default_safety_plan([0.1, -0.1, 0.2, 1.0], 5)
    assert plan.shape == (5, 4) and plan.dtype == np.float32
    assert np.allclose(plan[:, :2], [0.1, -0.1]) and np.all(np.diff(plan[:, 2]) > 0) and np.all(plan[:, 3] == 1)
    top = default_safety_plan([0.0, 0.0, 0.5, 0.0], 3)
    assert np.allclose(top[:, 2], 0.5)
    assert default_safety_plan(None, 2).shape == (2, 4)
