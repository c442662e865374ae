"""One small example of every message in shared.contracts, tensors included (for the codec tests)."""

from __future__ import annotations

import inspect

import numpy as np
from pydantic import BaseModel

from shared import contracts as c
from shared.tensors import encode_array

S = 8  # frame side of the examples (the codec does not care about IMAGE_SIZE)
_rng = np.random.default_rng(0)


def _frames(*shape: int) -> np.ndarray:
    return _rng.integers(0, 256, (*shape, S, S, 3), dtype=np.uint8)


def _inst(i: int = 1) -> c.Instance:
    return c.Instance(id=i, label="object", name="spoon", score=0.5, bbox=[0, 0, 2, 2], area=4)


def _ids(*shape: int) -> np.ndarray:
    return _rng.integers(0, 3, (*shape, S, S), dtype=np.int32)


def _depth(*shape: int) -> np.ndarray:
    return _rng.random((*shape, S, S), dtype=np.float32)


PLAN = [[0.1, 0.0, 0.2, 0.0], [0.2, 0.1, 0.1, 1.0]]
VERDICT = dict(index=0, status="safe", reason="ok", score=0.9, unsafe_step=None)
LAYER = c.StaticLayer(id=2, mask=encode_array(np.eye(S, dtype=np.uint8)), depth=encode_array(_depth()))


def examples() -> dict[type[BaseModel], BaseModel]:
    out = [
        c.ErrorDetail(field="images", message="bad"),
        c.ErrorResponse(error="invalid request", detail=[c.ErrorDetail(field="x", message="y")], request_id="r"),
        c.StageHealth(ready=True, breaker="half_open", consecutive_failures=2, rejected=1),
        c.Readiness(service="gateway", ready=True, stages={"depth": c.StageHealth(ready=False, error="down")}),
        c.TensorInfo(name="frames", datatype="uint8", shape=[-1, -1, S, S, 3], description="predicted frames"),
        c.ImageInfo(height=S, width=S),
        c.ActionInfo(dim=2, names=["x", "y"], units=["m", "m"], low=[-1.0, -1.0], high=[1.0, 1.0]),
        c.PlanLimitsInfo(max_plans=4, max_steps=8),
        c.SpecInfo(name="tiny", image=c.ImageInfo(height=S, width=S), proprio_dim=2,
                   action=c.ActionInfo(dim=2, names=["x", "y"], units=["m", "m"], low=[-1.0, -1.0], high=[1.0, 1.0]),
                   plans=c.PlanLimitsInfo(max_plans=4, max_steps=8)),
        c.ServiceInfo(service="depth", ready=True, backend="embedded", model_name="depth", model_version="1",
                      inputs=[c.TensorInfo(name="images", datatype="uint8", shape=[-1, S, S, 3])], outputs=[],
                      spec=c.SpecInfo(name="tiny", image=c.ImageInfo(height=S, width=S), proprio_dim=2,
                                      action=c.ActionInfo(dim=2, names=["x", "y"], units=["m", "m"], low=[-1.0, -1.0],
                                                          high=[1.0, 1.0]),
                                      plans=c.PlanLimitsInfo(max_plans=4, max_steps=8)),
                      stages={"verifier": "agrees"}),
        c.RolloutRequest(observations=encode_array(_frames(2)), proprio=[0, 0, 0.1, 0],
                         plans=encode_array(np.asarray([PLAN, PLAN], np.float32)), return_latents=True),
        c.TrustResult(in_region=True, distance=0.1, radius=1.0, error_bound=0.2),
        c.RolloutResponse(frames=encode_array(_frames(2, 2)), latents=encode_array(_rng.random((2, 2, 4, 3), np.float32)),
                          obs_latent=encode_array(np.zeros((4, 3), np.float32)),
                          trust=[c.TrustResult(in_region=False, distance=2.0, radius=1.0, error_bound=0.2)], model="m"),
        _inst(),
        c.SegmentRequest(images=encode_array(_frames(3)), prompts=["pan"], return_overlay=True),
        c.SegmentResponse(id_maps=encode_array(_ids(2)), instances=[[_inst()], []], overlays=["aGk=", "aGk="], backend="b"),
        c.InpaintRequest(images=encode_array(_frames(1)), masks=encode_array(np.ones((1, S, S), np.uint8))),
        c.InpaintResponse(images=encode_array(_frames(1)), backend="b"),
        c.DepthRequest(images=encode_array(_frames(2)), id_maps=encode_array(_ids(2))),
        c.InstanceDepth(id=1, depth=0.9),
        c.DepthResponse(depth=encode_array(_depth(2)), instance_depth=[[c.InstanceDepth(id=1, depth=1.0)], []], backend="b"),
        c.DistractorRequest(frame0=encode_array(_frames()), frame_k=encode_array(_frames()), id_map=encode_array(_ids()),
                            instances=[_inst(1), _inst(2)], overlay=None, k=3),
        c.DistractorScore(id=1, score=0.7, flagged=True, reason="faded"),
        c.DistractorResponse(distractor_ids=[1], scores=[c.DistractorScore(id=1, score=0.7, flagged=True)], backend="b"),
        LAYER,
        c.VerifyRequest(instruction="pick", frames=encode_array(_frames(2, 2)), id_maps=encode_array(_ids(2, 2)),
                        instances=[[[_inst()], []], [[], [_inst(2)]]], depth=encode_array(_depth(2, 2)),
                        static_layers=[LAYER, LAYER]),
        c.PlanVerdict(**VERDICT),
        c.VerifyResponse(decision="execute", selected=0, reason="ok", verdicts=[c.PlanVerdict(**VERDICT)], backend="b"),
        c.SelectRequest(observation="aGk=", plans=[PLAN], safety_plan=PLAN, deadline_ms=500.0),
        c.DistractorOut(mask_id=1, bbox=[0, 0, 1, 1], score=0.5),
        c.PlanResult(**VERDICT, frames=["aGk="]),
        c.SelectResponse(decision="escalate", selected=None, reason_code="deadline", plans=[c.PlanResult(**VERDICT)],
                         distractors=[], timings_ms={"total": 1.0}, request_id="r", decision_id="d"),
        c.ReimagineRequest(observation="aGk=", plans=[PLAN, PLAN], mode="direct"),
        c.ReimagineResponse(mode="reoi", frames=encode_array(_frames(2, 2)), inpainted_observation=None,
                            distractors=[c.DistractorOut(mask_id=1, bbox=[0, 0, 1, 1], score=0.5)],
                            timings_ms={"total": 2.0}, request_id="r"),
    ]
    return {type(m): m for m in out}


def contract_classes() -> set[type[BaseModel]]:
    """Every message class that shared.contracts defines."""
    return {v for v in vars(c).values() if inspect.isclass(v) and issubclass(v, BaseModel) and v.__module__ == c.__name__}
