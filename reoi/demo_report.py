"""The demo's self-contained HTML report (images as data URLs) and its main images as PNGs.

Inputs are the gateway's JSON answers (dicts) and the demo scene; images are H,W,3 uint8 (64 px,
shown enlarged and pixelated).
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

ANNOTATED_PX = 256  # side of the annotated distractor image
THUMB_PX = 112     # shown width of one frame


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


def _verdict(plan: dict) -> str:
    colour = {"safe": "#1a7f37", "unsafe": "#c62828", "fails_task": "#b26a00"}.get(plan["status"], "#333")
    step = f", unsafe at step {plan['unsafe_step']}" if plan.get("unsafe_step") else ""
    return (f'<b style="color:{colour}">{plan["status"]}</b> (score {plan["score"]:.2f}{step}): '
            f"{html.escape(plan['reason'])}")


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
    head = (f"<h1>ReOI decision: {html.escape(decision['decision'])}"
            f"{'' if chosen is None else f' plan {chosen}'}</h1>"
            f"<p>request {decision['request_id']} &middot; DINO-WM baseline (mode=direct): {baseline['decision']}"
            f"{'' if baseline['selected'] is None else ' plan ' + str(baseline['selected'])}</p>")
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
    for plan, base_plan, (true_rgb, record), mode, direct_k in zip(
            decision["plans"], baseline["plans"], futures, scene.modes, direct_frames):
        k = plan["index"]
        outcome = ("success" if record.success else "task not done") + (
            f", COLLISION with {', '.join(record.collided_with)}" if record.collision else ", no collision")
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
            "h2{margin-top:24px}</style>" + "".join(sections))
    path = out_dir / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
