"""The task and embodiment as data: a `TaskSpec` loaded from YAML (`specs/<name>.yaml` or any path).

Every process loads the spec named by `settings.spec` (`REOI_SPEC`, or `--spec NAME|PATH` on the CLI)
and reads image size, action space, plan limits, labels, the safety-check rule, the verifier's
thresholds and the depth range from it, never from module constants. `specs/kitchen.yaml` is the
shipped simulator's kitchen (the numbers the code used before the spec existed).

A spec that does not parse or validate raises `SpecError`, whose message names the file and the
field (`specs/x.yaml: action.axes.1.low: ...`), so a bad spec stops a process at start-up.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from shared.contracts import ActionInfo, ImageInfo, PlanLimitsInfo, SpecInfo

_CHECKOUT_SPECS = Path(__file__).resolve().parent.parent / "specs"
# The checkout's specs/, else ./specs (an installed package, e.g. the image, where WORKDIR holds specs/).
SPECS_DIR = _CHECKOUT_SPECS if _CHECKOUT_SPECS.is_dir() else Path.cwd() / "specs"
ROLES = ("robot", "target", "goal", "support", "object")
"""What an instance is to the task: robot (arm, gripper), target (the object to move), goal (where it
goes), support (surfaces things rest on), object (anything else: a possible distractor)."""


SPEC_SETTINGS = (
    "world_model_backend", "world_model_checkpoint", "world_model_substep_m", "segmentation_backend",
    "segmentation_prototypes", "inpainting_backend", "depth_backend", "depth_checkpoint", "verifier_backend",
)
"""The settings a spec's `settings:` section may give defaults for (shared.settings applies them): which backend
each stage runs and the checkpoints and data files it loads, so one embodiment's files ship with its spec."""


class SpecError(ValueError):
    """A spec that cannot be used; the message names the file and the field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Camera(_Strict):
    height: int = Field(ge=8, le=4096, description="frame height H the world model sees, pixels")
    width: int = Field(ge=8, le=4096, description="frame width W the world model sees, pixels (non-square allowed)")
    fit: Literal["crop", "letterbox"] = Field(
        "crop", description="how a frame of another aspect ratio is brought to H x W: centre crop or letterbox")
    intrinsics: list[list[float]] | None = Field(
        None, description="3x3 pinhole matrix K of an H x W frame (pixels), for backends that need 3-D")
    extrinsics: list[list[float]] | None = Field(
        None, description="4x4 world (metres) -> camera transform, for backends that need 3-D")
    projection: list[list[float]] | None = Field(
        None, description="3x4 world (metres) -> homogeneous pixel matrix of an H x W frame (K [R|t])")

    @model_validator(mode="after")
    def _shapes(self) -> "Camera":
        for name, rows, cols in (("intrinsics", 3, 3), ("extrinsics", 4, 4), ("projection", 3, 4)):
            value = getattr(self, name)
            if value is not None and (len(value) != rows or any(len(row) != cols for row in value)):
                raise ValueError(f"{name} must be a {rows}x{cols} matrix")
        return self


class Axis(_Strict):
    name: str = Field(min_length=1, description="axis name, e.g. x or gripper")
    unit: str = Field(description="unit of the axis values, e.g. m, rad, 1 (dimensionless)")
    low: float = Field(description="smallest allowed value, in `unit`")
    high: float = Field(description="largest allowed value, in `unit`")

    @model_validator(mode="after")
    def _bounds(self) -> "Axis":
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"need finite low < high, got [{self.low}, {self.high}]")
        return self


class ActionSpace(_Strict):
    axes: list[Axis] = Field(min_length=1, max_length=64, description="one entry per action dimension, in order")
    step: str = Field(min_length=1, description="what one plan step means to the robot")
    max_step_m: float | None = Field(None, gt=0, description="the farthest one step moves the end effector, metres")
    gripper_axis: str | None = Field(None, description="name of the gripper-command axis, if any")
    gripper_close_threshold: float | None = Field(None, description="gripper command above this closes the gripper")

    @model_validator(mode="after")
    def _names(self) -> "ActionSpace":
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ValueError(f"axis names must be unique, got {names}")
        if self.gripper_axis is not None and self.gripper_axis not in names:
            raise ValueError(f"gripper_axis {self.gripper_axis!r} is not one of the axes {names}")
        return self

    @property
    def dim(self) -> int:
        return len(self.axes)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def low(self) -> tuple[float, ...]:
        return tuple(a.low for a in self.axes)

    @property
    def high(self) -> tuple[float, ...]:
        return tuple(a.high for a in self.axes)


class Proprio(_Strict):
    names: list[str] = Field(min_length=1, max_length=64, description="proprioception entries, in order")

    @property
    def dim(self) -> int:
        return len(self.names)


class PlanLimits(_Strict):
    max_plans: int = Field(ge=1, le=1024, description="K: most candidate plans in one request")
    max_steps: int = Field(ge=1, le=1024, description="T: most steps in one plan")


class Label(_Strict):
    name: str = Field(min_length=1, description="finer class name, e.g. pepper")
    role: Literal[ROLES] = Field(description="what the instance is to the task")  # type: ignore[valid-type]
    prompts: list[str] = Field(min_length=1, description="text prompts of open-vocabulary segmenters")


class SafetyPlan(_Strict):
    rule: Literal["hold_and_lift", "hold"] = Field(
        description="hold_and_lift: keep every axis but `lift_axis`, raise that one `lift` per step (capped); "
        "hold: keep every axis where the robot is for every step (a planar pusher: nothing to lift)")
    lift_axis: str | None = Field(None, description="hold_and_lift: the axis the safety-check plan raises")
    lift: float = Field(0.0, ge=0, description="hold_and_lift: rise per step, in the lift axis' unit")
    home: list[float] = Field(description="the pose held when the request has no proprio (one value per axis)")

    @model_validator(mode="after")
    def _lift(self) -> "SafetyPlan":
        if self.rule == "hold_and_lift" and self.lift_axis is None:
            raise ValueError("rule hold_and_lift needs lift_axis")
        return self


class Verifier(_Strict):
    task_rule: Literal["pick_and_place", "push_to_zone"] = Field(
        description="pick_and_place: the target must be carried by the robot and end in the goal; push_to_zone: "
        "the target (pushed, top-down camera) must end mostly inside the goal zone, and neither robot nor target may "
        "touch an object (services/verifier/push_rule.py)")
    reference_px: int = Field(
        ge=8, description="pixel thresholds below are given at this min(H, W); scaled to the camera's")
    distractors: dict[str, Any] = Field(
        default_factory=dict, description="services.verifier.config.DistractorConfig fields (px at reference_px)")
    geometry: dict[str, Any] = Field(
        default_factory=dict, description="services.verifier.config.GeometryConfig fields (px at reference_px; m)")


class PlaneDepth(_Strict):
    """A top-down camera over a flat table: depth = camera_height_m - the height of what a pixel shows."""

    camera_height_m: float = Field(gt=0, description="depth of the table plane (camera height above it), metres")
    heights_m: dict[str, float] = Field(
        default_factory=dict, description="height above the table of each role's top surface, metres (roles not "
        "named: 0, the table); the robot's must be the largest, it is above everything it touches")

    @model_validator(mode="after")
    def _roles(self) -> "PlaneDepth":
        unknown = sorted(set(self.heights_m) - set(ROLES))
        if unknown:
            raise ValueError(f"heights_m: unknown roles {unknown}, known: {list(ROLES)}")
        if any(not 0 <= h < self.camera_height_m for h in self.heights_m.values()):
            raise ValueError("heights_m: every height must be in [0, camera_height_m)")
        return self

    def height_of(self, role: str) -> float:
        return float(self.heights_m.get(role, 0.0))


class DepthRange(_Strict):
    near_m: float = Field(gt=0, description="depth of the nearest scene point, metres")
    far_m: float = Field(gt=0, description="depth of the farthest scene point, metres")
    plane: PlaneDepth | None = Field(
        None, description="the `plane` depth backend's geometry (top-down camera over a flat table); unused otherwise")

    @model_validator(mode="after")
    def _order(self) -> "DepthRange":
        if not self.near_m < self.far_m:
            raise ValueError(f"need near_m < far_m, got {self.near_m}, {self.far_m}")
        return self


class TaskSpec(_Strict):
    """One task and embodiment: camera, action space, proprio, plan limits, labels, rules, thresholds."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$", description="the spec's name")
    description: str = ""
    camera: Camera
    action: ActionSpace
    proprio: Proprio
    plans: PlanLimits
    labels: list[Label] = Field(min_length=1)
    instruction: str = Field(min_length=1, max_length=2000, description="the default task instruction")
    safety_plan: SafetyPlan
    verifier: Verifier
    depth: DepthRange
    settings: dict[str, Any] = Field(
        default_factory=dict, description="this spec's defaults of REOI_* settings (SPEC_SETTINGS: backends, "
        "checkpoint and data paths relative to the repository root); a value set in the environment still wins")

    @model_validator(mode="after")
    def _consistent(self) -> "TaskSpec":
        names = self.action.names
        unknown = sorted(set(self.settings) - set(SPEC_SETTINGS))
        if unknown:
            raise ValueError(f"settings: {unknown} cannot be set by a spec; these can: {list(SPEC_SETTINGS)}")
        if self.safety_plan.lift_axis is not None and self.safety_plan.lift_axis not in names:
            raise ValueError(f"safety_plan.lift_axis {self.safety_plan.lift_axis!r} is not one of the axes {list(names)}")
        if len(self.safety_plan.home) != self.action.dim:
            raise ValueError(f"safety_plan.home has {len(self.safety_plan.home)} values for {self.action.dim} axes")
        for axis, value in zip(self.action.axes, self.safety_plan.home):
            if not axis.low <= value <= axis.high:
                raise ValueError(f"safety_plan.home: {axis.name}={value} is outside [{axis.low}, {axis.high}]")
        if len({label.name for label in self.labels}) != len(self.labels):
            raise ValueError("labels: names must be unique")
        return self

    @property
    def image_shape(self) -> tuple[int, int]:
        """(H, W) of the frames every stage exchanges."""
        return self.camera.height, self.camera.width

    @property
    def prompt_text(self) -> str:
        """Every label's prompts as one '. '-separated detector prompt ("robot arm. gripper. ... object.")."""
        return " ".join(f"{p}." for label in self.labels for p in label.prompts)

    def role_of(self, name: str) -> str | None:
        return next((label.role for label in self.labels if label.name == name), None)

    def info(self) -> SpecInfo:
        """The part every process must agree on (the `spec` object of GET /v1/info)."""
        axes = self.action.axes
        return SpecInfo(
            name=self.name, image=ImageInfo(height=self.camera.height, width=self.camera.width),
            action=ActionInfo(dim=len(axes), names=[a.name for a in axes], units=[a.unit for a in axes],
                              low=[a.low for a in axes], high=[a.high for a in axes]),
            proprio_dim=self.proprio.dim,
            plans=PlanLimitsInfo(max_plans=self.plans.max_plans, max_steps=self.plans.max_steps),
        )


def disagreements(mine: SpecInfo, theirs: SpecInfo) -> list[str]:
    """Where another process's spec differs from this one's: [] when they agree."""
    out = []
    if theirs.name != mine.name:
        out.append(f"spec {theirs.name!r}, not {mine.name!r}")
    if theirs.image != mine.image:
        out.append(f"image {theirs.image.height}x{theirs.image.width}, not {mine.image.height}x{mine.image.width}")
    if theirs.action.dim != mine.action.dim:
        out.append(f"action.dim {theirs.action.dim}, not {mine.action.dim}")
    elif (theirs.action.low, theirs.action.high) != (mine.action.low, mine.action.high):
        out.append(f"action bounds {theirs.action.low}..{theirs.action.high}, not {mine.action.low}..{mine.action.high}")
    if theirs.proprio_dim != mine.proprio_dim:
        out.append(f"proprio_dim {theirs.proprio_dim}, not {mine.proprio_dim}")
    if theirs.plans != mine.plans:
        out.append(f"plans {theirs.plans.max_plans}x{theirs.plans.max_steps}, not {mine.plans.max_plans}x{mine.plans.max_steps}")
    return out


def _field(loc: tuple) -> str:
    return ".".join(str(p) for p in loc) or "(top level)"


def spec_path(name_or_path: str | Path) -> Path:
    """'kitchen' -> specs/kitchen.yaml; anything with a suffix or a slash -> that path."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or "/" in text or "\\" in text:
        return Path(text).expanduser()
    return SPECS_DIR / f"{text}.yaml"


def parse_spec(text: str, source: str = "<spec>") -> TaskSpec:
    """YAML text -> TaskSpec, or SpecError naming `source` and the first bad fields."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SpecError(f"{source}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise SpecError(f"{source}: expected a mapping of spec fields, got {type(data).__name__}")
    try:
        return TaskSpec.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(f"{_field(e['loc'])}: {e['msg']}" for e in exc.errors()[:5])
        raise SpecError(f"{source}: {problems}") from None


def load_spec(name_or_path: str | Path) -> TaskSpec:
    """A spec by name (specs/<name>.yaml) or path; SpecError if missing or invalid."""
    path = spec_path(name_or_path)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SPECS_DIR.glob("*.yaml")))
        raise SpecError(f"{path}: no such spec file (shipped specs: {known})")
    return _load_cached(path.resolve(), path.stat().st_mtime_ns)


@lru_cache(maxsize=16)
def _load_cached(path: Path, stamp: int) -> TaskSpec:
    return parse_spec(path.read_text(), str(path))


def spec_of(settings: Any) -> TaskSpec:
    """The spec a process runs with: `settings.spec` (REOI_SPEC), default kitchen."""
    return load_spec(getattr(settings, "spec", "kitchen"))
