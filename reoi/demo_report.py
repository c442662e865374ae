"""The demo's self-contained HTML report (images as data URLs) and its main images as PNGs.

Inputs are the gateway's JSON answers (dicts) and the demo scene; images are H,W,3 uint8 (the spec's camera,
shown enlarged and pixelated).
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

import numpy as np

ANNOTATED_PX = 256  # side of the annotated distractor image
THUMB_PX = 112     # shown width of one frame
STATUS_COLOURS = {"safe": "#1a7f37", "unsafe": "#c62828", "fails_task": "#b26a00"}
_CLEARANCE = re.compile(r"clearance (\d+(?:\.\d+)?)")


def _geometry():
    """The geometric verifier's scoring constants for the current spec (its pixel thresholds scaled to the camera)
    and the camera's metres per pixel at the table's centre (None where the spec has no projection)."""
    from services.verifier.config import configs_from_spec
    from shared.settings import get_settings
    from shared.spec import spec_of

    spec = spec_of(get_settings())
    return configs_from_spec(spec)[1], metres_per_pixel(spec.camera.projection)


def metres_per_pixel(projection: list[list[float]] | None, step_m: float = 0.01) -> float | None:
    """projection: the spec's 3x4 world (metres, table frame) -> homogeneous pixels; the length on the table of
    one pixel at the table's centre, along x (None without a projection)."""
    if projection is None:
        return None
    p = np.asarray(projection, np.float64)
    a, b = p @ [0.0, 0.0, 0.0, 1.0], p @ [step_m, 0.0, 0.0, 1.0]
    return step_m / float(np.linalg.norm(a[:2] / a[2] - b[:2] / b[2]))


def clearance_m(plan: dict) -> float | None:
    """The verifier's clearance (0..1, in its reason) in metres: 1 is a 0.15 m depth gap or 8 px in the image
    (about 0.14 m at the table), so the figure is approximate and caps at 0.15 m; None without one."""
    found = _CLEARANCE.search(plan.get("reason") or "")
    return None if found is None else float(found.group(1)) * _geometry()[0].clearance_depth_m


def score_sentence() -> str:
    cfg, px_m = _geometry()
    about = "" if px_m is None else f" (about {cfg.clearance_px * px_m:.2f} m)"
    return (f"Score (geometric verifier; 0 for unsafe and failing plans): {cfg.w_clearance:g} &times; clearance + "
            f"{1 - cfg.w_clearance:g} &times; how centred the target ends in the goal (fit), where clearance is the "
            f"smallest robot-obstacle gap over the plan's frames, full (1.0) at a {cfg.clearance_depth_m:g} m depth gap "
            f"or {cfg.clearance_px:g} px{about} in the image; the safe plan with the "
            f"highest score is executed.")


def _png(rgb: np.ndarray) -> str:
    from shared.tensors import encode_png

    return encode_png(rgb)


def _img(b64png: str, width: int = THUMB_PX, title: str = "") -> str:
    return (f'<img src="data:image/png;base64,{b64png}" width="{width}" title="{html.escape(title)}" '
            f'style="image-rendering:pixelated">')


def annotate_distractors(overlay_png: str | None, observation: np.ndarray, distractors: list[dict]) -> np.ndarray:
    """The numbered segmentation overlay (or the observation), enlarged, with a red box + id per distractor."""
    import cv2

    from shared.tensors import decode_image

    base = decode_image(overlay_png) if overlay_png else observation
    big = cv2.resize(base, (ANNOTATED_PX, ANNOTATED_PX), interpolation=cv2.INTER_NEAREST)
    scale = ANNOTATED_PX / observation.shape[1]        # bboxes are in observation pixels
    for d in distractors:
        x0, y0, x1, y1 = (int(round(v * scale)) for v in d["bbox"])
        cv2.rectangle(big, (x0, y0), (x1 - 1, y1 - 1), (255, 0, 0), 2)
        cv2.putText(big, f"#{d['mask_id']}", (x0, max(12, y0 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 0, 0), 1)
    return big


def _strip(frames: list[str], label: str) -> str:
    cells = "".join(f"<td>{_img(f, title=f'{label} step {t + 1}')}</td>" for t, f in enumerate(frames))
    return f"<tr><th>{html.escape(label)}</th>{cells}</tr>"


def _frames_of(tensor: dict) -> np.ndarray:
    from shared.tensors import Tensor

    return Tensor.model_validate(tensor).to_numpy()


def _status(plan: dict) -> str:
    return f'<b style="color:{STATUS_COLOURS.get(plan["status"], "#333")}">{html.escape(plan["status"])}</b>'


def _reason(plan: dict) -> str:
    """The verifier's reason, its clearance also in metres."""
    metres = clearance_m(plan)
    text = html.escape(plan["reason"])
    return text if metres is None else _CLEARANCE.sub(lambda m: f"{m.group(0)} &asymp; {metres:.2f} m", text, count=1)


def _verdict(plan: dict) -> str:
    step = f", unsafe at step {plan['unsafe_step']}" if plan.get("unsafe_step") else ""
    return f"{_status(plan)} (score {plan['score']:.2f}{step}): {_reason(plan)}"


def _outcome(record) -> str:
    return ("success" if record.success else "task not done") + (
        f", COLLISION with {', '.join(record.collided_with)}" if record.collision else ", no collision")


def _clearance_cell(plan: dict, metres: float | None) -> str:
    if metres is not None:
        return f"{metres:.2f} m"
    return f"0 m (contact, step {plan['unsafe_step']})" if plan["status"] == "unsafe" and plan.get("unsafe_step") else "—"


def summary_table(decision: dict, baseline: dict, outcomes: list[str], modes: list[str]) -> str:
    """One row per plan: ReOI's status, score, clearance and reason, the baseline's verdict, the true outcome."""
    rows = []
    for plan, base, outcome, mode in zip(decision["plans"], baseline["plans"], outcomes, modes):
        k, metres = plan["index"], clearance_m(plan)
        chosen = k == decision["selected"]
        rows.append(
            f"<tr{' class=selected' if chosen else ''}><td>{k}{' &larr; executed' if chosen else ''}</td>"
            f"<td>{html.escape(mode)}</td><td>{_status(plan)}</td><td>{plan['score']:.2f}</td>"
            f"<td>{_clearance_cell(plan, metres)}</td><td>{_reason(plan)}</td>"
            f"<td>{_status(base)} ({base['score']:.2f})</td><td>{html.escape(outcome)}</td></tr>")
    head = "".join(f"<th>{c}</th>" for c in ("plan", "sampler mode", "ReOI status", "score", "clearance", "reason",
                                              "DINO-WM baseline", "true outcome"))
    return f"<table class=summary><tr>{head}</tr>{''.join(rows)}</table>"


def _why(decision: dict) -> str:
    safe = sorted((p for p in decision["plans"] if p["status"] == "safe"), key=lambda p: -p["score"])
    if decision["selected"] is None or not safe:
        return "No plan was judged safe, so the gateway escalates to a human."
    if len(safe) == 1:
        return f"Plan {decision['selected']} is the only safe plan (score {safe[0]['score']:.2f})."
    return (f"Plan {decision['selected']} has the highest score of the {len(safe)} safe plans "
            f"({safe[0]['score']:.2f}, against plan {safe[1]['index']}'s {safe[1]['score']:.2f}).")


def write_report(out_dir: Path, scene, decision: dict, baseline: dict, direct: dict, reimagined: dict,
                 segmented: dict) -> Path:
    """-> out_dir/report.html; also out_dir/images/: observation, distractors, inpainted and per plan a
    sheet plan_K.png (rows: simulator truth, direct rollout, ReOI judged frames)."""
    from shared.tensors import decode_image

    images = out_dir / "images"
    images.mkdir(parents=True, exist_ok=True)
    futures = scene.true_futures()
    direct_frames = _frames_of(direct["frames"])                       # K,T,H,W,3
    annotated = annotate_distractors((segmented.get("overlays") or [None])[0], scene.observation, decision["distractors"])
    inpainted = reimagined.get("inpainted_observation")
    top = {"observation": _png(scene.observation), "distractors": _png(annotated)}
    if inpainted:
        top["inpainted"] = inpainted
    for name, b64 in top.items():
        (images / f"{name}.png").write_bytes(base64.b64decode(b64))

    chosen = decision["selected"]
    outcomes = [_outcome(record) for _, record in futures]
    head = (f"<h1>ReOI decision: {html.escape(decision['decision'])}"
            f"{'' if chosen is None else f' plan {chosen}'}</h1>"
            f"<p>request {decision['request_id']} &middot; DINO-WM baseline (mode=direct): {baseline['decision']}"
            f"{'' if baseline['selected'] is None else ' plan ' + str(baseline['selected'])}</p>"
            f"{summary_table(decision, baseline, outcomes, scene.modes)}"
            f"<p class=why>{_why(decision)} {score_sentence()}</p>")
    timings = "".join(f"<tr><td>{html.escape(k)}</td><td>{v:.1f}</td></tr>" for k, v in decision["timings_ms"].items())
    found = ", ".join(f"#{d['mask_id']} {d['label']} (score {d['score']:.2f})" for d in decision["distractors"]) or "none"
    truth_names = ", ".join(d.name for d in scene.sim.scene.distractors) or "none"
    sections = [
        head,
        "<table><tr><th>observation</th><th>detected distractors</th><th>inpainted observation</th></tr><tr>"
        f"<td>{_img(top['observation'], 256)}</td><td>{_img(top['distractors'], 256)}</td>"
        f"<td>{_img(inpainted, 256) if inpainted else 'no distractor: not inpainted'}</td></tr></table>",
        f"<p>distractors found: {html.escape(found)} &middot; placed by the simulator: {html.escape(truth_names)}</p>",
        f"<details><summary>timings (ms)</summary><table>{timings}</table></details>",
    ]
    for plan, base_plan, (true_rgb, _), outcome, mode, direct_k in zip(
            decision["plans"], baseline["plans"], futures, outcomes, scene.modes, direct_frames):
        k = plan["index"]
        pick = " &larr; selected" if k == chosen else ""
        rows = [
            _strip([_png(f) for f in true_rgb], "simulator (truth)"),
            _strip([_png(f) for f in direct_k], "direct rollout"),
            _strip(plan.get("frames") or [], "ReOI (judged)"),
        ]
        judged = [decode_image(f) for f in plan.get("frames") or []] or list(np.zeros_like(direct_k))
        sheet = np.concatenate([np.concatenate(list(rows_k), 1) for rows_k in (true_rgb, direct_k, judged)], 0)
        (images / f"plan_{k}.png").write_bytes(base64.b64decode(_png(sheet)))
        sections.append(
            f"<h2>plan {k} <small>({html.escape(mode)})</small>{pick}</h2>"
            f"<p>ReOI verdict: {_verdict(plan)}<br>DINO-WM baseline verdict: {_verdict(base_plan)}<br>"
            f"true outcome: <b>{html.escape(outcome)}</b></p><table>{''.join(rows)}</table>")
    page = ("<!doctype html><meta charset=utf-8><title>reoi demo</title>"
            "<style>body{font:14px sans-serif;margin:20px}td,th{padding:2px;text-align:left;vertical-align:middle}"
            "h2{margin-top:24px}.summary{border-collapse:collapse;margin:8px 0}"
            ".summary td,.summary th{border:1px solid #ccc;padding:3px 6px}.summary tr.selected{background:#e8f5e9}"
            ".summary td:first-child,.summary td:nth-child(5){white-space:nowrap}"
            ".why{max-width:1100px}</style>" + "".join(sections))
    path = out_dir / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
