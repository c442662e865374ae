"""Every request and response on the wire, in one place (pydantic v2).

Array fields are `Tensor`s; their documented shapes use these letters:
  N images in a batch, H,W frame size (the spec's camera), B or K plans, T plan steps, A action dim,
  P patches, D latent dim.
Sizes and bounds come from the task spec (shared/spec.py), checked by the process that receives them
(gateway.validation, the services' serving classes), not from field constraints here.
A service checks the shapes it receives with `shared.tensors.expect_shape`, so a wrong shape is a 422
naming the field, never a 500.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from shared.constants import LABELS
from shared.tensors import ID_DTYPES_DOC, Tensor

IDS = f"ids in {ID_DTYPES_DOC}"  # how an id map travels (shared.tensors.encode_ids)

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
ran out), implausible (an answer fit the contract but not the world), gateway_error (a bug of the gateway's own),
record_failed (the decision could not be written to the decision log, so it is not given)."""
DeadlineMs = Annotated[float, Field(gt=0, le=3_600_000, description="time budget of this request in milliseconds "
                                    "(default: settings.default_deadline_ms or the X-Request-Deadline header)")]
MAX_DIM = 64        # most values in an action or proprio vector any spec may have (shared.spec.ActionSpace)
MAX_COUNT = 1024    # most plans, or steps per plan, any spec may allow (shared.spec.PlanLimits)


def _check_finite(values: list[float]) -> list[float]:
    for i, value in enumerate(values):
        if not math.isfinite(value):
            raise ValueError(f"entry {i} is not a finite number")
    return values


Action = Annotated[list[float], Field(min_length=1, max_length=MAX_DIM), AfterValidator(_check_finite)]
"""One action: A values in the spec's action axes and units (kitchen: x, y, z waypoint in metres in the table
frame + gripper command, > 0.5 closes). Dim and bounds are checked against the spec."""
Plan = Annotated[list[Action], Field(min_length=1, max_length=MAX_COUNT)]
Proprio = Annotated[list[float], Field(min_length=1, max_length=MAX_DIM), AfterValidator(_check_finite)]
BBox = Annotated[list[int], Field(min_length=4, max_length=4)]
"""[x0, y0, x1, y1] in pixels, x1/y1 exclusive."""


class ErrorDetail(BaseModel):
    field: str = Field(description="the bad field, dotted with list indices (plans.0.3: plan 0, step 3), or body/path")
    message: str = Field(description="what is wrong with it")


class ErrorResponse(BaseModel):
    """The body of every error answer (404, 405, 413, 422, 502, 503)."""

    error: str = Field(description="what went wrong, in a few words")
    detail: list[ErrorDetail] = Field([], description="one entry per bad field")
    request_id: str | None = Field(None, description="the request's id (X-Request-ID), for the logs")


class StageHealth(BaseModel):
    """What the gateway knows of one stage: its /readyz (cached) and its circuit breaker."""

    ready: bool = Field(description="the stage's /readyz answered 200 (cached for settings.readiness_cache_s)")
    breaker: Literal["closed", "open", "half_open"] = Field(
        "closed", description="its circuit breaker: closed (calls go through), open (escalate at once), half_open "
        "(one probe call decides)")
    consecutive_failures: int = Field(0, description="failures or timeouts in a row, since the last success")
    rejected: int = Field(0, description="number of requests escalated at once while the breaker was open")
    error: str | None = Field(None, description="why the stage is not ready, as its /readyz said (or why it could "
                              "not be asked)")


class Readiness(BaseModel):
    service: str = Field(description="the process")
    ready: bool = Field(description="whether it serves requests now")
    backend: str | None = Field(None, description="the loaded backend's kind")
    model: str | None = Field(None, description="the loaded model (name@version)")
    error: str | None = Field(None, description="why it is not ready (loading failed, spec mismatch, credentials, "
                              "decision log, ...)")
    stages: dict[str, StageHealth] | None = Field(None, description="gateway only: each stage's health and breaker")


# ---- metadata (GET /v1/info on every process; KServe v2 model metadata in spirit) ----------------


class TensorInfo(BaseModel):
    name: str = Field(description="the request or response field")
    datatype: str = Field(description="numpy dtype of the array (uint8, int32, float32), several joined by | where any is "
                          "accepted (id maps: uint8|int16|int32), or png for a base64 image")
    shape: list[int] = Field(description="dimensions in elements, outermost first, -1 where one varies from request to request")
    description: str = Field("", description="what the array holds, with units")


class ImageInfo(BaseModel):
    height: int = Field(description="frame height H, pixels")
    width: int = Field(description="frame width W, pixels")


class ActionInfo(BaseModel):
    dim: int = Field(description="A: values per action")
    names: list[str] = Field(description="per axis: its name")
    units: list[str] = Field(description="per axis: its unit")
    low: list[float] = Field(description="per axis: smallest allowed value, in that axis' unit (`units`)")
    high: list[float] = Field(description="per axis: largest allowed value, in that axis' unit (`units`)")


class PlanLimitsInfo(BaseModel):
    max_plans: int = Field(description="K: most plans per request")
    max_steps: int = Field(description="T: most steps per plan")


class SpecInfo(BaseModel):
    """The part of the task spec every process must agree on."""

    name: str = Field(description="the spec's name (specs/<name>.yaml)")
    image: ImageInfo = Field(description="the camera frame every stage exchanges")
    action: ActionInfo = Field(description="the action space")
    proprio_dim: int = Field(description="values in the proprio vector")
    plans: PlanLimitsInfo = Field(description="request limits")


class ServiceInfo(BaseModel):
    service: str = Field(description="the process: gateway, world_model, segmentation, inpainting, depth, verifier")
    ready: bool = Field(description="whether its backend is loaded and fits the spec (as /readyz)")
    backend: str | None = Field(None, description="the loaded backend's kind, e.g. embedded")
    model_name: str | None = Field(None, description="the loaded model (checkpoint folder or model id)")
    model_version: str | None = Field(None, description="the model's version (training steps), if known")
    precision: str | None = Field(
        None, description="compute precision of the backend's forward passes (float32, or bfloat16 under "
        "REOI_TORCH_DTYPE), where the backend reports it")
    inputs: list[TensorInfo] = Field(description="arrays the main operation takes")
    outputs: list[TensorInfo] = Field(description="arrays it answers")
    spec: SpecInfo = Field(description="the task spec this process runs with")
    stages: dict[str, str] | None = Field(
        None, description="gateway only: per stage service, 'agrees' or why its spec or info does not fit")


# ---- world model -------------------------------------------------------------------------------


class RolloutRequest(BaseModel):
    observations: Tensor = Field(description="N_h,H,W,3 uint8: observation history, oldest first (1..3 frames)")
    proprio: Proprio | None = Field(None, description="the robot's state at the last observation, in the spec's proprio names and units (kitchen: gripper x, y, z in metres, closed 0/1)")
    plans: Tensor = Field(description="B,T,4 float32 action plans, rolled out in one batch")
    rows: list[int] | None = Field(
        None, min_length=2, max_length=2, description="[start, stop): roll out only plans start..stop-1 of `plans` "
        "(frames, latents and trust of those rows); the other plans still set the sub-steps, which the plans of one "
        "request share, so the rows' frames equal the whole request's (the gateway's pipelined chunks, "
        "REOI_GATEWAY_PLAN_CHUNK)")
    return_latents: bool = Field(False, description="also return the predicted patch latents")
    return_trust: bool = Field(False, description="also check each (observation, plan) against the trust region")
    return_novelty: bool = Field(False, description="also score the last observation's encoder patches against the "
                                 "world model's clean-scene novelty bank (novelty is null if it has none)")


class TrustResult(BaseModel):
    """Whether an (observation, plan) pair lies in the world model's trust region (Knuth et al. 2021)."""

    in_region: bool = Field(description="whether the pair lies in the region (its rollout is trusted)")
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
    model: str = Field(description="the model that predicted the frames (name@version)")


# ---- segmentation ------------------------------------------------------------------------------


class Instance(BaseModel):
    id: int = Field(ge=1, description="value of this instance in the id map")
    label: Label = Field(description="the instance's role: robot, target, goal, support or object")
    name: str = Field(description="finer class, e.g. pepper, pan, spoon, object")
    score: float = Field(ge=0.0, le=1.0, description="the segmenter's confidence, 0..1")
    bbox: BBox = Field(description="[x0, y0, x1, y1] in pixels, x1/y1 exclusive")
    area: int = Field(ge=0, description="pixels in the mask")


class SegmentRequest(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    prompts: list[str] | None = Field(None, max_length=32, description="optional text prompts (backends that support them)")
    return_overlay: bool = Field(False, description="also return the numbered mask overlay (PNG) per image")


class SegmentResponse(BaseModel):
    id_maps: Tensor = Field(description=f"N,H,W {IDS}: instance id per pixel, 0 = table/background")
    instances: list[list[Instance]] = Field(description="per image: the instances of its id map")
    overlays: list[str] | None = Field(None, description="per image: base64 PNG with numbered masks")
    backend: str = Field(description="the backend that answered")


# ---- inpainting --------------------------------------------------------------------------------


class InpaintRequest(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    masks: Tensor = Field(description="N,H,W uint8: nonzero pixels are filled in")


class InpaintResponse(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    backend: str = Field(description="the backend that answered")


# ---- depth -------------------------------------------------------------------------------------


class DepthRequest(BaseModel):
    images: Tensor = Field(description="N,H,W,3 uint8")
    id_maps: Tensor | None = Field(None, description=f"N,H,W {IDS}: if given, also return each instance's median depth")


class InstanceDepth(BaseModel):
    id: int = Field(description="the instance's id in the id map")
    depth: float = Field(description="median depth of its pixels, metres (larger is farther)")


class DepthResponse(BaseModel):
    depth: Tensor = Field(description="N,H,W float32 depth along the optical axis, larger is farther; in metres "
                          "(relative backends map onto the camera's metric range: the verifier's tolerances are metres)")
    instance_depth: list[list[InstanceDepth]] | None = Field(None, description="per image, when id_maps were given")
    backend: str = Field(description="the backend that answered")


# ---- verifier ----------------------------------------------------------------------------------


class DistractorRequest(BaseModel):
    frame0: Tensor = Field(description="H,W,3 uint8: the observation (rollout frame 0)")
    frame_k: Tensor = Field(description="H,W,3 uint8: the k-th predicted frame of the safety-check rollout")
    id_map: Tensor = Field(description=f"H,W {IDS}: segmentation of frame0")
    instances: list[Instance] = Field(description="the instances of id_map")
    overlay: str | None = Field(None, description="base64 PNG numbered mask overlay (for VLM backends)")
    k: int = Field(5, ge=1, description="which rollout step frame_k is (1-based)")
    novelty: Tensor | None = Field(None, description="H_p,W_p float32: the world model's patch novelty of frame0 "
                                   "(RolloutResponse.novelty; > 1: farther from its clean scenes than they go)")


class DistractorScore(BaseModel):
    id: int = Field(description="the instance's id")
    score: float = Field(description="how strongly the region degraded, 0..1")
    flagged: bool = Field(description="whether it is judged a novel distractor")
    reason: str = Field("", description="the cues behind the score")


class DistractorResponse(BaseModel):
    distractor_ids: list[int] = Field(description="flagged ids: of the request's instances or of region_instances")
    scores: list[DistractorScore] = Field(description="one per candidate instance")
    backend: str = Field(description="the backend that answered")
    regions: Tensor | None = Field(None, description=f"H,W {IDS}: novel regions the segmentation gave no instance of "
                                   "their own (over background or known instances, never over an `object` one), "
                                   "ids of region_instances, 0 elsewhere")
    region_instances: list[Instance] = Field([], description="the instances of regions (label object), all flagged")
    groups: list[list[int]] = Field([], description="flagged ids that are pieces of one object (2 or more each, the "
                                    "largest piece first, no id in two groups): reported as one distractor")


class StaticLayer(BaseModel):
    """An object layer present in every predicted frame (a reinserted distractor)."""

    id: int = Field(description="the layer's instance id in the observation")
    label: Label = Field("object", description="its role label")
    mask: Tensor = Field(description="H,W uint8: nonzero where the layer is")
    depth: Tensor = Field(description="H,W float32: the layer's depth (valid under the mask)")


class VerifyRequest(BaseModel):
    instruction: str = Field(min_length=1, max_length=2000, description="the task in words")
    frames: Tensor | None = Field(None, description="K,T,H,W,3 uint8: the frames to judge (composited in reoi mode); "
                                  "only for a verifier whose GET /v1/info lists `frames` among its inputs (it reads "
                                  "pixels: a VLM, the push rule), a 422 naming `frames` there when missing")
    id_maps: Tensor = Field(description=f"K,T,H,W {IDS}: layers of each predicted frame (before compositing)")
    instances: list[list[list[Instance]]] = Field(description="K x T lists of the instances in id_maps")
    depth: Tensor = Field(description="K,T,H,W float32: depth of each predicted frame (before compositing)")
    static_layers: list[StaticLayer] = Field([], description="object layers present in every frame (reinserted "
                                             "distractors, observed obstacles)")


class PlanVerdict(BaseModel):
    index: int = Field(description="the plan's index in the request (0-based)")
    status: Status = Field(description="safe; unsafe (a collision); fails_task (e.g. the target never reaches the goal)")
    reason: str = Field(description="why, in words")
    score: float = Field(description="how good a safe plan is, 0..1 (clearance and task); 0 when not safe")
    unsafe_step: int | None = Field(None, description="first step (1-based) judged unsafe")


class VerifyResponse(BaseModel):
    decision: Decision = Field(description="execute plan `selected`, or escalate")
    selected: int | None = Field(description="the chosen plan's index, null when escalating")
    reason: str = Field(description="why, in words")
    verdicts: list[PlanVerdict] = Field(description="one per plan")
    backend: str = Field(description="the backend that answered")


# ---- gateway (the robot's API) -----------------------------------------------------------------

DEFAULT_INSTRUCTION = "Pick up the green pepper and put it in the pan without touching anything else."


_PLANS_DOC = ("K candidate plans of T actions each (all the same T), each action A values in the spec's axes and "
              "units (kitchen: x, y, z in metres in the table frame + gripper command 0..1, > 0.5 closes); K, T, A and "
              "the per-axis bounds are the spec's: GET /v1/info")
_OBSERVATION_DOC = "base64 PNG or JPEG of the camera frame, RGB, H x W pixels as the spec's camera (GET /v1/info)"
_PROPRIO_DOC = "the robot's state at the observation, in the spec's proprio names (kitchen: gripper x, y, z in metres, closed 0/1)"
_SAFETY_DOC = ("T actions of an in-distribution plan rolled out to find novel distractors (default: the spec's rule; "
               "kitchen: hold the gripper and lift it 1 cm per step)")


class SelectRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")  # a misspelt field (safty_plan) is a 422, never silently ignored

    observation: str = Field(description=_OBSERVATION_DOC)
    proprio: Proprio | None = Field(None, description=_PROPRIO_DOC)
    plans: list[Plan] = Field(min_length=1, max_length=MAX_COUNT, description=_PLANS_DOC)
    instruction: str | None = Field(None, min_length=1, max_length=2000,
                                    description="the task in words, for the verifier (default: the spec's instruction)")
    mode: Mode = Field("reoi", description="reoi: the paper's method; direct: verify the raw rollouts (DINO-WM "
                       "baseline); trust_region: direct, rejecting plans outside the world model's trust region")
    safety_plan: Plan | None = Field(None, description=_SAFETY_DOC)
    return_frames: bool = Field(False, description="also answer each plan's judged frames as base64 PNGs")
    deadline_ms: DeadlineMs | None = Field(None, description="time budget of this request in milliseconds (default: "
                                           "the X-Request-Deadline header, else settings.default_deadline_ms)")

    @model_validator(mode="after")
    def _plans_share_length(self) -> "SelectRequest":
        steps = {len(p) for p in self.plans}
        if len(steps) > 1:
            raise ValueError(f"plans: all plans must have the same number of steps, got {sorted(steps)}")
        return self


class DistractorOut(BaseModel):
    mask_id: int = Field(description="the distractor's id in the observation's segmentation")
    bbox: BBox = Field(description="[x0, y0, x1, y1] in pixels of the observation as the robot sent it, x1/y1 "
                       "exclusive (mapped back from the spec's H x W frame when the gateway cropped or letterboxed it)")
    score: float = Field(description="how strongly the region degraded in the safety-check rollout, 0..1")
    label: str = Field("object", description="the instance's role label (robot, target, goal, support, object)")
    parts: list[int] = Field([], description="every segment id of this distractor when it was found in several "
                             "pieces (mask_id first; bbox covers them all); empty for one piece")


class PlanResult(PlanVerdict):
    reason_code: ReasonCode = Field("verified", description="why this verdict, stable for programs (see ReasonCode)")
    frames: list[str] | None = Field(None, description="base64 PNG per step of the judged rollout, H x W pixels as "
                                     "the spec's camera (if asked)")


class SelectResponse(BaseModel):
    decision: Decision = Field(description="execute: run plan `selected`; escalate: ask a human (no plan is safe, "
                               "or a stage failed)")
    selected: int | None = Field(description="index of the plan to execute (0-based), null when escalating")
    reason_code: ReasonCode = Field("verified", description="why, stable for programs (see ReasonCode)")
    plans: list[PlanResult] = Field(description="one verdict per plan, by index")
    distractors: list[DistractorOut] = Field(description="novel distractors found in the observation (reoi mode)")
    timings_ms: dict[str, float] = Field(description="milliseconds per stage call, and `total`")
    request_id: str = Field(description="the request's id (also the X-Request-ID header and in every log line)")
    decision_id: str | None = Field(
        None, description="the gateway's unique id of this decision, as in its decision record (request_id is the client's)")


class ReimagineRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    observation: str = Field(description=_OBSERVATION_DOC)
    proprio: Proprio | None = Field(None, description=_PROPRIO_DOC)
    plans: list[Plan] = Field(min_length=1, max_length=MAX_COUNT, description=_PLANS_DOC)
    mode: Mode = Field("reoi", description="reoi, direct or trust_region, as in /v1/select")
    safety_plan: Plan | None = Field(None, description=_SAFETY_DOC)
    deadline_ms: DeadlineMs | None = Field(None, description="time budget of this request in milliseconds (default: "
                                           "the X-Request-Deadline header, else settings.default_deadline_ms)")


class ReimagineResponse(BaseModel):
    mode: Mode = Field(description="the mode the frames were imagined in")
    frames: Tensor = Field(description="K,T,H,W,3 uint8 (composited in reoi mode)")
    inpainted_observation: str | None = Field(None, description="base64 PNG of the observation as the stages saw it "
                                              "(the spec's H x W) with the distractors inpainted; reoi mode with "
                                              "distractors only")
    distractors: list[DistractorOut] = Field(description="novel distractors found in the observation (reoi mode)")
    timings_ms: dict[str, float] = Field(description="milliseconds per stage call, and `total`")
    request_id: str = Field(description="the request's id (also the X-Request-ID header)")
