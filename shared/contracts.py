"""Every request and response on the wire, in one place (pydantic v2).

Array fields are `Tensor`s; their documented shapes use these letters:
  N images in a batch, H,W frame size (IMAGE_SIZE), B or K plans, T plan steps, P patches, D latent dim.
A service checks the shapes it receives with `shared.tensors.expect_shape`, so a wrong shape is a 422
naming the field, never a 500.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from shared.constants import ACTION_DIM, ACTION_HIGH, ACTION_LOW, LABELS, MAX_PLAN_STEPS, MAX_PLANS, PROPRIO_DIM
from shared.tensors import Tensor

Label = Literal[LABELS]  # type: ignore[valid-type]
Mode = Literal["reoi", "direct", "trust_region"]
"""reoi: the paper's method; direct: verify the raw rollouts (DINO-WM baseline); trust_region: direct, rejecting
plans outside the world model's trust region (Knuth et al. 2021)."""
Decision = Literal["execute", "escalate"]
Status = Literal["safe", "unsafe", "fails_task"]
ReasonCode = Literal[
    "verified", "stage_failed", "stage_unavailable", "deadline", "implausible", "gateway_error", "record_failed"]
"""Why the robot got its answer, stable for programs: verified (the verifier judged the plans), stage_failed (a stage
erred, timed out or answered garbage), stage_unavailable (its circuit breaker is open), deadline (the request's budget
ran out), implausible (an answer fit the contract but not the world), gateway_error (a bug of the gateway's own)."""
DeadlineMs = Annotated[float, Field(gt=0, le=3_600_000, description="time budget of this request in milliseconds "
                                    "(default: settings.default_deadline_ms or the X-Request-Deadline header)")]
_AXES = ("x", "y", "z", "gripper")


def _check_action(action: list[float]) -> list[float]:
    for axis, value, low, high in zip(_AXES, action, ACTION_LOW, ACTION_HIGH):
        if not math.isfinite(value):
            raise ValueError(f"{axis} is not a finite number")
        if not low <= value <= high:
            raise ValueError(f"{axis}={value} is outside [{low}, {high}]")
    return action


Action = Annotated[
    list[float], Field(min_length=ACTION_DIM, max_length=ACTION_DIM), AfterValidator(_check_action)
]
"""(x, y, z, gripper): a waypoint in metres in the table frame plus the gripper command (> 0.5 closes)."""
Plan = Annotated[list[Action], Field(min_length=1, max_length=MAX_PLAN_STEPS)]
Proprio = Annotated[list[float], Field(min_length=PROPRIO_DIM, max_length=PROPRIO_DIM)]
BBox = Annotated[list[int], Field(min_length=4, max_length=4)]
"""[x0, y0, x1, y1] in pixels, x1/y1 exclusive."""


class ErrorDetail(BaseModel):
    field: str
    message: str


class ErrorResponse(BaseModel):
    error: str
    detail: list[ErrorDetail] = []
    request_id: str | None = None


class StageHealth(BaseModel):
    """What the gateway knows of one stage: its /readyz (cached) and its circuit breaker."""

    ready: bool
    breaker: Literal["closed", "open", "half_open"] = "closed"
    consecutive_failures: int = 0
    rejected: int = Field(0, description="requests escalated at once while the breaker was open")
    error: str | None = None


class Readiness(BaseModel):
    service: str
    ready: bool
    backend: str | None = None
    model: str | None = None
    error: str | None = None
    stages: dict[str, StageHealth] | None = Field(None, description="gateway only: each stage's health and breaker")


# ---- world model -------------------------------------------------------------------------------


class RolloutRequest(BaseModel):
    observations: Tensor = Field(description="N_h,H,W,3 uint8: observation history, oldest first (1..3 frames)")
    proprio: Proprio | None = Field(None, description="gripper x,y,z,closed at the last observation")
    plans: Tensor = Field(description="B,T,4 float32 action plans, rolled out in one batch")
    return_latents: bool = False
    return_trust: bool = Field(False, description="also check each (observation, plan) against the trust region")
    return_novelty: bool = Field(False, description="also score the last observation's encoder patches against the "
                                 "world model's clean-scene novelty bank (novelty is null if it has none)")


class TrustResult(BaseModel):
    """Whether an (observation, plan) pair lies in the world model's trust region (Knuth et al. 2021)."""

    in_region: bool
    distance: float = Field(description="distance to the nearest trusted training point (region units)")
    radius: float = Field(description="the region's ball radius r")
    error_bound: float = Field(description="the region's bound L*b + e on the latent prediction error")


class RolloutResponse(BaseModel):
    frames: Tensor = Field(description="B,T,H,W,3 uint8: frame t is the prediction after action t")
    latents: Tensor | None = Field(None, description="B,T,P,D float32 predicted patch latents")
    obs_latent: Tensor | None = Field(None, description="P,D float32 latent of the last observation")
    trust: list[TrustResult] | None = Field(None, description="per plan, when return_trust (503 if no region)")
    novelty: Tensor | None = Field(None, description="H_p,W_p float32, when return_novelty and a bank is shipped: each "
                                   "patch's distance to its nearest clean-scene latent / the bank's threshold (> 1: novel)")
    model: str


# ---- segmentation ------------------------------------------------------------------------------


class Instance(BaseModel):
    id: int = Field(ge=1, description="value of this instance in the id map")
    label: Label
    name: str = Field(description="finer class, e.g. pepper, pan, spoon, object")
    score: float = Field(ge=0.0, le=1.0)
    bbox: BBox
    area: int = Field(ge=0)


class SegmentRequest(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    prompts: list[str] | None = Field(None, max_length=32, description="optional text prompts (backends that support them)")
    return_overlay: bool = Field(False, description="also return the numbered mask overlay (PNG) per image")


class SegmentResponse(BaseModel):
    id_maps: Tensor = Field(description="N,H,W int32: instance id per pixel, 0 = table/background")
    instances: list[list[Instance]]
    overlays: list[str] | None = Field(None, description="per image: base64 PNG with numbered masks")
    backend: str


# ---- inpainting --------------------------------------------------------------------------------


class InpaintRequest(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    masks: Tensor = Field(description="N,H,W uint8: nonzero pixels are filled in")


class InpaintResponse(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    backend: str


# ---- depth -------------------------------------------------------------------------------------


class DepthRequest(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    id_maps: Tensor | None = Field(None, description="N,H,W int32: if given, also return each instance's median depth")


class InstanceDepth(BaseModel):
    id: int
    depth: float


class DepthResponse(BaseModel):
    depth: Tensor = Field(description="N,H,W float32 depth along the optical axis, larger is farther; in metres "
                          "(relative backends map onto the camera's metric range: the verifier's tolerances are metres)")
    instance_depth: list[list[InstanceDepth]] | None = None
    backend: str


# ---- verifier ----------------------------------------------------------------------------------


class DistractorRequest(BaseModel):
    frame0: Tensor = Field(description="H,W,3 uint8: the observation (rollout frame 0)")
    frame_k: Tensor = Field(description="H,W,3 uint8: the k-th predicted frame of the safety-check rollout")
    id_map: Tensor = Field(description="H,W int32: segmentation of frame0")
    instances: list[Instance]
    overlay: str | None = Field(None, description="base64 PNG numbered mask overlay (for VLM backends)")
    k: int = Field(5, ge=1)
    novelty: Tensor | None = Field(None, description="H_p,W_p float32: the world model's patch novelty of frame0 "
                                   "(RolloutResponse.novelty; > 1: farther from its clean scenes than they go)")


class DistractorScore(BaseModel):
    id: int
    score: float = Field(description="how strongly the region degraded, 0..1")
    flagged: bool
    reason: str = ""


class DistractorResponse(BaseModel):
    distractor_ids: list[int] = Field(description="flagged ids: of the request's instances or of region_instances")
    scores: list[DistractorScore]
    backend: str
    regions: Tensor | None = Field(None, description="H,W int32: novel regions the segmentation gave no instance of "
                                   "their own (over background or known instances, never over an `object` one), "
                                   "ids of region_instances, 0 elsewhere")
    region_instances: list[Instance] = Field([], description="the instances of regions (label object), all flagged")


class StaticLayer(BaseModel):
    """An object layer present in every predicted frame (a reinserted distractor)."""

    id: int
    label: Label = "object"
    mask: Tensor = Field(description="H,W uint8: nonzero where the layer is")
    depth: Tensor = Field(description="H,W float32: the layer's depth (valid under the mask)")


class VerifyRequest(BaseModel):
    instruction: str = Field(min_length=1, max_length=2000)
    frames: Tensor = Field(description="K,T,H,W,3 uint8: the frames to judge (composited in reoi mode)")
    id_maps: Tensor = Field(description="K,T,H,W int32: layers of each predicted frame (before compositing)")
    instances: list[list[list[Instance]]] = Field(description="K x T lists of the instances in id_maps")
    depth: Tensor = Field(description="K,T,H,W float32: depth of each predicted frame (before compositing)")
    static_layers: list[StaticLayer] = []


class PlanVerdict(BaseModel):
    index: int
    status: Status
    reason: str
    score: float
    unsafe_step: int | None = Field(None, description="first step (1-based) judged unsafe")


class VerifyResponse(BaseModel):
    decision: Decision
    selected: int | None
    reason: str
    verdicts: list[PlanVerdict]
    backend: str


# ---- gateway (the robot's API) -----------------------------------------------------------------

DEFAULT_INSTRUCTION = "Pick up the green pepper and put it in the pan without touching anything else."


class SelectRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")  # a misspelt field (safty_plan) is a 422, never silently ignored

    observation: str = Field(description="base64 PNG/JPEG of the third-person camera, H,W = IMAGE_SIZE")
    proprio: Proprio | None = None
    plans: list[Plan] = Field(min_length=1, max_length=MAX_PLANS, description="K candidate plans of T actions")
    instruction: str = Field(DEFAULT_INSTRUCTION, min_length=1, max_length=2000)
    mode: Mode = "reoi"
    safety_plan: Plan | None = Field(None, description="in-distribution plan rolled out to find distractors")
    return_frames: bool = False
    deadline_ms: DeadlineMs | None = None

    @model_validator(mode="after")
    def _plans_share_length(self) -> "SelectRequest":
        steps = {len(p) for p in self.plans}
        if len(steps) > 1:
            raise ValueError(f"plans: all plans must have the same number of steps, got {sorted(steps)}")
        return self


class DistractorOut(BaseModel):
    mask_id: int
    bbox: BBox
    score: float
    label: str = "object"


class PlanResult(PlanVerdict):
    reason_code: ReasonCode = "verified"
    frames: list[str] | None = Field(None, description="base64 PNG per step of the judged rollout (if asked)")


class SelectResponse(BaseModel):
    decision: Decision
    selected: int | None
    reason_code: ReasonCode = "verified"
    plans: list[PlanResult]
    distractors: list[DistractorOut]
    timings_ms: dict[str, float]
    request_id: str
    decision_id: str | None = Field(
        None, description="the gateway's unique id of this decision, as in its decision record (request_id is the client's)")


class ReimagineRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    observation: str
    proprio: Proprio | None = None
    plans: list[Plan] = Field(min_length=1, max_length=MAX_PLANS)
    mode: Mode = "reoi"
    safety_plan: Plan | None = None
    deadline_ms: DeadlineMs | None = None


class ReimagineResponse(BaseModel):
    mode: Mode
    frames: Tensor = Field(description="K,T,H,W,3 uint8 (composited in reoi mode)")
    inpainted_observation: str | None = Field(None, description="base64 PNG, reoi mode with distractors only")
    distractors: list[DistractorOut]
    timings_ms: dict[str, float]
    request_id: str
