"""The demo and bench reports in a real browser: headless Chromium lays each page out, a probe script
measures the key elements (summary table, aligned frame strips) and a screenshot is taken.

Skipped when no Chromium is installed (`.ci/run` installs the Debian package `chromium`).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from shared.tensors import encode_array, encode_png

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
pytestmark = [pytest.mark.slow, pytest.mark.skipif(CHROMIUM is None, reason="no chromium installed")]
K, T, SIDE = 3, 4, 64

# Runs after the page (and its data-URL images) loaded: the boxes of the elements the layout relies on.
PROBE = """<script>window.addEventListener('load', () => {
  const box = e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; };
  const out = {
    summary_head: [...document.querySelectorAll('table.summary tr:first-child th')].map(c => c.textContent),
    summary_rows: [...document.querySelectorAll('table.summary tr')].slice(1).map(r => [...r.cells].map(c => c.textContent)),
    summary_box: [...document.querySelectorAll('table.summary')].map(box),
    first_image_box: [...document.querySelectorAll('img')].slice(0, 1).map(box),
    strips: [...document.querySelectorAll('table.strips')].map(t => [...t.querySelectorAll('img')].map(box)),
    cells: [...document.querySelectorAll('td')].map(c => c.textContent),
  };
  const pre = document.createElement('pre'); pre.id = 'probe'; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});</script>"""


def _frames(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (n, SIDE, SIDE, 3), dtype=np.uint8)


def _browse(page: Path, shot: Path) -> dict:
    """Lay `page` out in headless Chromium: -> the probe's measurements; writes the screenshot `shot`."""
    probed = page.with_name(page.stem + "_probed.html")
    probed.write_text(page.read_text(encoding="utf-8") + PROBE, encoding="utf-8")
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
             f"--user-data-dir={page.parent / 'chromium-profile'}", "--window-size=1280,1600",
             "--virtual-time-budget=10000"]
    dom = subprocess.run([*flags, "--dump-dom", probed.as_uri()], capture_output=True, text=True, timeout=180)
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom.stdout, re.S)
    assert found, f"no probe output; chromium said: {dom.stderr[-1000:]}"
    subprocess.run([*flags, f"--screenshot={shot}", page.as_uri()], capture_output=True, timeout=180, check=True)
    import html

    return json.loads(html.unescape(found.group(1)))


def _assert_screenshot(shot: Path) -> None:
    import cv2

    image = cv2.imread(str(shot))
    assert image is not None and image.shape[:2] == (1600, 1280), shot
    assert image.reshape(-1, 3).std(0).max() > 10, "the screenshot is blank"


def _demo_report(folder: Path) -> Path:
    from reoi.demo_report import write_report

    record = [SimpleNamespace(success=True, collision=False, collided_with=[]),
              SimpleNamespace(success=False, collision=True, collided_with=["pressure_pot"]),
              SimpleNamespace(success=False, collision=False, collided_with=[])]
    scene = SimpleNamespace(observation=_frames(1, 0)[0], modes=["back_high", "direct_low", "drop_early"],
                            sim=SimpleNamespace(scene=SimpleNamespace(distractors=[SimpleNamespace(name="pressure_pot")])),
                            true_futures=lambda: [(_frames(T, 10 + k), record[k]) for k in range(K)])
    plans = [dict(index=0, status="safe", score=0.42, unsafe_step=None,
                  reason="no contact in 4 steps (clearance 0.29); the target ends in the goal (fit 0.93)"),
             dict(index=1, status="unsafe", score=0.0, unsafe_step=3, reason="step 3: robot overlaps distractor #6"),
             dict(index=2, status="fails_task", score=0.0, unsafe_step=None, reason="step 4: the target is not visible")]
    frames = [encode_png(f) for f in _frames(T, 5)]
    decision = {"decision": "execute", "selected": 0, "request_id": "r1", "timings_ms": {"total": 1.0},
                "distractors": [{"mask_id": 6, "bbox": [10, 10, 30, 30], "score": 1.0, "label": "object"}],
                "plans": [{**p, "frames": frames} for p in plans]}
    baseline = {"decision": "execute", "selected": 1, "plans": [
        {**p, "status": "safe", "score": 0.8, "unsafe_step": None,
         "reason": "no contact in 4 steps (clearance 0.77); the target ends in the goal (fit 0.91)"} for p in plans]}
    direct = {"frames": encode_array(np.stack([_frames(T, 20 + k) for k in range(K)])).model_dump()}
    return write_report(folder, scene, decision, baseline, direct, {"inpainted_observation": encode_png(_frames(1, 1)[0])},
                        {"overlays": [encode_png(_frames(1, 2)[0])]})


def _bench_report(folder: Path) -> Path:
    from sim.bench.metrics import TRUE_LABELS, VERDICT_STATUSES
    from sim.bench.report import write_html
    from sim.bench.runner import PREDICTORS

    methods = ("direct", "reoi", "oracle")
    quality = {"ssim_full": 0.9, "psnr_full": 25.0, "ssim_id": 0.95, "psnr_id": 28.0, "target_end_error_px": float("nan"),
               "target_lost_rate": float("nan"), "ssim_full_by_step": [0.95, 0.9, 0.88, 0.87]}
    rates = {"success_rate": 0.5, "collision_rate": 0.0, "escalation_rate": 0.5}
    empty_kind = {"success_rate": float("nan"), "collision_rate": float("nan")}
    verifier = {"verification_accuracy": 0.75, "selection_accuracy": 0.5, "wrong_verdict_reasons": {"why [good]": 1},
                "confusion": {t: {s: 0 for s in VERDICT_STATUSES} for t in TRUE_LABELS}}
    summary = {
        "trials": 1, "seed": 0, "distractors_file": "default.json", "plans": K, "horizon": T, "system": "in-process",
        "wall_s": 1.0, "trust_region_mode": "gateway",
        "prediction_quality": {m: dict(quality) for m in PREDICTORS}, "planning": {m: dict(rates) for m in methods},
        "verifier_by_method": {m: dict(verifier) for m in methods},
        "planning_by_trial_kind": {"distractor_in_the_way": {"trials": 1, **{m: dict(rates) for m in methods}},
                                   "no_distractor_in_the_way": {"trials": 0, **{m: dict(empty_kind) for m in methods}}},
        "diagnostics": {"detection": {"recall": float("nan"), "precision": float("nan"), "tp": 0, "truth": 0, "detected": 0},
                        "inpainting": {"mae_distractor_region": 10.0, "raw_mae_distractor_region": 50.0},
                        "compositing": {"accuracy": 0.9, "occluded_accuracy": float("nan")},
                        "trials_with_a_good_plan": 1.0},
    }
    trial = SimpleNamespace(observation=_frames(1, 0)[0], clean_observation=_frames(1, 1)[0],
                            modes=["back_high", "direct_low", "front_low"], true_rgb=np.stack([_frames(T, k) for k in range(K)]))
    pick = {"direct": 1, "reoi": 0, "oracle": 0}
    row = {"index": 0, "seed": 7, "distractors": 1, "labels": ["good", "collision", "fails"],
           "methods": {m: {"selected": k, "reasons": ["ok"] * K, "success": k == 0, "collision": k == 1, "escalated": False}
                       for m, k in pick.items()}}
    frames = {mode: np.stack([_frames(T, 30 + k) for k in range(K)]) for mode in ("direct", "reoi")}
    output = SimpleNamespace(trial=trial, row=row, inpainted=_frames(1, 3)[0], frames=frames)
    folder.mkdir(parents=True)
    return write_html(folder, summary, [output])


def test_reports_lay_out_in_chromium(tmp_path):
    demo = _browse(_demo_report(tmp_path / "demo"), tmp_path / "demo.png")
    _assert_screenshot(tmp_path / "demo.png")
    # the demo opens with the summary of the K plans, above every image
    assert [h.strip() for h in demo["summary_head"]] == ["plan", "sampler mode", "ReOI status", "score", "clearance",
                                                        "reason", "DINO-WM baseline", "true outcome"]
    assert len(demo["summary_rows"]) == K
    assert demo["summary_box"][0][1] < demo["first_image_box"][0][1]
    first = demo["summary_rows"][0]
    assert first[0].startswith("0") and "executed" in first[0] and first[2] == "safe" and first[4].endswith(" m")
    assert "≈" in first[5] and first[7] == "success, no collision"
    assert "COLLISION with pressure_pot" in demo["summary_rows"][1][7]

    bench = _browse(_bench_report(tmp_path / "bench"), tmp_path / "bench.png")
    _assert_screenshot(tmp_path / "bench.png")
    assert not any("nan" in cell for cell in bench["cells"]) and "—" in bench["cells"]
    assert bench["strips"], "no frame strips"
    for strip in bench["strips"]:        # true / direct / reoi strips of one plan start at the same x
        assert len(strip) == 3 and max(b[0] for b in strip) - min(b[0] for b in strip) < 1, strip
