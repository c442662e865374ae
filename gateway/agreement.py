"""Whether every stage runs with the gateway's spec, and the gateway's own GET /v1/info.

The gateway reads each stage's GET /v1/info (`Stages.stage_infos`) when its readiness is first asked
(the start-up probes of `reoi up`, compose and Stack) and again on every probe while they do not all
agree; once they do, the answer is kept for RECHECK_S seconds (a stage replaced by one on another spec
is found at the next probe after that). While any stage disagrees or cannot be read, /readyz is 503
and names the stage and the difference. What the stages said they run (`stage_models`: backend, model
and precision per service) is kept in `app.state.stage_models`, and every decision record carries it.
Whether the verifier reads the frames' pixels (its info lists `frames` among its inputs) is kept in
`app.state.verifier_reads_frames`: until a ready verifier says it does not, the gateway sends them. A verifier
replaced by one that reads them (a VLM rolled out behind the same Service) is read at the first probe after
RECHECK_S; until then its verify calls are 422s naming `frames`, and the gateway escalates (fails closed).
"""

from __future__ import annotations

import time

from fastapi import FastAPI

from shared.contracts import ServiceInfo
from shared.service import split_model, tensor_info
from shared.spec import disagreements

AGREES = "agrees"
RECHECK_S = 30.0     # how long an agreement is trusted before the next probe reads the stages again


def stage_model(info: ServiceInfo) -> dict[str, str]:
    """What a stage runs, for the decision log: backend, model (name@version) and precision, where it says."""
    model = info.model_name and "@".join(filter(None, (info.model_name, info.model_version)))
    return {key: value for key, value in (("backend", info.backend), ("model", model), ("precision", info.precision))
            if value}


async def stage_report(app: FastAPI) -> dict[str, str]:
    """Per stage: 'agrees', or why not (unreachable, no /v1/info, another spec). Sets app.state.stage_models to
    what the stages that answered and are ready run (`stage_model`)."""
    stages, mine = app.state.backend, app.state.spec.info()
    report, models = {}, {}
    infos = await stages.stage_infos()
    for service, theirs in infos.items():
        if isinstance(theirs, str):
            report[service] = theirs
        else:
            problems = disagreements(mine, theirs.spec)
            report[service] = "; ".join(problems) if problems else AGREES
            if theirs.ready:                 # a stage still loading names no backend yet
                models[service] = stage_model(theirs)
    app.state.stage_models = models
    app.state.verifier_reads_frames = reads_frames(infos.get("verifier"))
    return report


def reads_frames(info: ServiceInfo | str | None) -> bool:
    """Whether a verifier wants the frames in its verify requests: False only when it is ready and its info leaves
    `frames` out of its inputs (a backend that judges the layers alone)."""
    if not isinstance(info, ServiceInfo) or not info.ready:
        return True
    return any(tensor.name == "frames" for tensor in info.inputs)


async def stage_agreement(app: FastAPI) -> str | None:
    """The gateway's extra readiness condition: None when every stage agrees, else why not. The agreement is kept
    for RECHECK_S only once every stage is also ready (so stage_models names every stage's loaded model)."""
    agreed_at = getattr(app.state, "stages_agreed_at", None)
    if agreed_at is not None and time.monotonic() - agreed_at < RECHECK_S:
        return None
    report = await stage_report(app)
    app.state.stage_report = report
    bad = {service: why for service, why in report.items() if why != AGREES}
    if not bad:
        app.state.stages_agreed_at = time.monotonic() if len(app.state.stage_models) == len(report) else None
        return None
    app.state.stages_agreed_at = None
    return f"stages do not fit the gateway's spec {app.state.spec.name!r}: " + "; ".join(
        f"{service}: {why}" for service, why in bad.items())


async def gateway_info(app: FastAPI) -> ServiceInfo:
    spec, stages = app.state.spec, getattr(app.state, "backend", None)
    ready = await app.state.readiness(app)
    (h, w), a = spec.image_shape, spec.action
    fitted = {"crop": "centre-cropped", "letterbox": "letterboxed"}[spec.camera.fit]
    axes = ", ".join(f"{x.name} [{x.unit}] in [{x.low:g}, {x.high:g}]" for x in a.axes)
    model_name, model_version = split_model(ready.model)
    return ServiceInfo(
        service="gateway", ready=ready.ready, backend=getattr(stages, "name", None), model_name=model_name,
        model_version=model_version,
        inputs=[tensor_info("observation", "png", [h, w, 3], "base64 PNG/JPEG camera frame, RGB; other sizes up to "
                            f"{app.state.settings.max_image_pixels} pixels are {fitted} to H x W"),
                tensor_info("plans", "float32", [-1, -1, a.dim],
                            f"K <= {spec.plans.max_plans} plans of T <= {spec.plans.max_steps} actions: {axes}"),
                tensor_info("proprio", "float32", [spec.proprio.dim], ", ".join(spec.proprio.names))],
        outputs=[tensor_info("frames", "png", [-1, -1, h, w, 3], "per plan and step, the judged frame (return_frames)")],
        spec=spec.info(), stages=getattr(app.state, "stage_report", None),
    )
