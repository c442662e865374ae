"""The robot's request checked against the task spec, before any stage is called.

Image size, plan count K, steps T, action dim A and per-axis bounds, and the proprio dim all come from
the spec (`app.state.spec`), not from field constraints: a violation is a 422 whose `detail` names each
bad field (`plans.0.3`: plan 0, step 3; `plans.0.3.2`: its third value), as pydantic's own errors do.
"""

from __future__ import annotations

import numpy as np
from fastapi.exceptions import RequestValidationError

from gateway.frames import FrameMap, fit_frame, frame_map
from shared.spec import TaskSpec
from shared.tensors import TensorDecodeError, decode_image

MAX_ERRORS = 10   # a request with more bad entries names the first ones


def read_observation(data: str, spec: TaskSpec, max_pixels: int | None = None) -> np.ndarray:
    """The robot's base64 PNG/JPEG of any size and aspect -> H,W,3 uint8 of the spec's camera (gateway.frames:
    cropped or letterboxed as the spec says, antialiased). Without `max_pixels` only the spec's own size is
    accepted. Anything else is a TensorDecodeError naming `observation`."""
    return read_camera_frame(data, spec, max_pixels)[0]


def read_camera_frame(data: str, spec: TaskSpec, max_pixels: int | None = None) -> tuple[np.ndarray, FrameMap]:
    """As `read_observation`, and the FrameMap from the fitted frame back to the robot's camera pixels."""
    image = decode_image(data, field="observation", max_pixels=max_pixels)  # the header's size is checked first
    height, width = spec.image_shape
    h, w = image.shape[:2]
    if (h, w) == (height, width):
        return image, FrameMap(h, w)
    if max_pixels is None:
        raise TensorDecodeError(
            "observation", f"image is {w}x{h} pixels, expected {width}x{height} (spec {spec.name!r})")
    return fit_frame(image, height, width, spec.camera.fit), frame_map(h, w, height, width, spec.camera.fit)


def _fits(plans: list, spec: TaskSpec) -> bool:
    """Fast path (one numpy pass): every plan T <= max_steps steps of A in-bounds values."""
    try:
        array = np.asarray(plans, np.float64)
    except ValueError:                                # ragged: the slow path names the entry
        return False
    action = spec.action
    return (array.ndim == 3 and array.shape[1] <= spec.plans.max_steps and array.shape[2] == action.dim
            and bool(((array >= action.low) & (array <= action.high)).all()))


def _plan_errors(plan: list[list[float]], loc: tuple, spec: TaskSpec, errors: list[dict]) -> None:
    action, limit = spec.action, spec.plans.max_steps
    if len(plan) > limit:
        errors.append({"loc": loc, "msg": f"has {len(plan)} steps, the spec allows at most {limit}"})
        return
    for t, values in enumerate(plan):
        if len(values) != action.dim:
            errors.append({"loc": (*loc, t), "msg": f"has {len(values)} values, the spec's action has {action.dim} "
                           f"({', '.join(action.names)})"})
            continue
        for a, (value, axis) in enumerate(zip(values, action.axes)):
            if not axis.low <= value <= axis.high:
                errors.append({"loc": (*loc, t, a), "msg": f"{axis.name}={value:g} is outside "
                               f"[{axis.low:g}, {axis.high:g}] {axis.unit}"})
        if len(errors) >= MAX_ERRORS:
            return


def check_request(request, spec: TaskSpec) -> None:
    """SelectRequest / ReimagineRequest against the spec: RequestValidationError (422) naming every bad field."""
    errors: list[dict] = []
    if len(request.plans) > spec.plans.max_plans:
        errors.append({"loc": ("plans",), "msg": f"has {len(request.plans)} plans, the spec allows at most "
                       f"{spec.plans.max_plans}"})
    elif not _fits(request.plans, spec):
        for k, plan in enumerate(request.plans):
            _plan_errors(plan, ("plans", k), spec, errors)
            if len(errors) >= MAX_ERRORS:
                break
    if request.safety_plan is not None:
        _plan_errors(request.safety_plan, ("safety_plan",), spec, errors)
    if request.proprio is not None and len(request.proprio) != spec.proprio.dim:
        errors.append({"loc": ("proprio",), "msg": f"has {len(request.proprio)} values, the spec's proprio has "
                       f"{spec.proprio.dim} ({', '.join(spec.proprio.names)})"})
    if errors:
        raise RequestValidationError([{"type": "value_error", **e, "loc": ("body", *e["loc"])} for e in errors[:MAX_ERRORS]])
