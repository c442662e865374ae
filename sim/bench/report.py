"""The benchmark's output: Markdown tables like the paper's (printed with rich) and a self-contained
HTML report (matplotlib plots and frame strips as data-URL PNGs)."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from sim.bench.metrics import TRUE_LABELS, VERDICT_STATUSES
from sim.bench.per_name import markdown_rows
from sim.bench.runner import PREDICTORS

STRIP_STEPS = 8   # predicted/true frames shown per strip
EMPTY = "—"       # a figure of an empty category (no trial, no pixel, ...)


def _f(value, fmt: str = ".2f") -> str:
    """value formatted, or EMPTY for None / NaN (a rate over no trials)."""
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return EMPTY
    return format(value, fmt)


def markdown_tables(s: dict) -> str:
    q, p, v, d = s["prediction_quality"], s["planning"], s["verifier_by_method"], s["diagnostics"]
    head = f"{s['trials']} trials, seed {s['seed']}, distractors {Path(s['distractors_file']).name}, K={s['plans']}, T={s['horizon']}"
    lines = [f"**{head}**", "", "Table 1: predicted frames vs the simulator's true frames", "",
             "| | SSIM full | PSNR full | SSIM in-dist. | PSNR in-dist. | target end error px | target lost |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {m} | {_f(q[m]['ssim_full'], '.3f')} | {_f(q[m]['psnr_full'])} | {_f(q[m]['ssim_id'], '.3f')} | "
              f"{_f(q[m]['psnr_id'])} | {_f(q[m]['target_end_error_px'], '.1f')} | {_f(q[m]['target_lost_rate'])} |"
              for m in PREDICTORS]
    lines += ["", "Table 2: planning (the selected plan executed in the simulator)", "",
              "| | success | collision | escalation | verification acc. | selection acc. |", "|---|---|---|---|---|---|"]
    lines += [f"| {m} | {_f(p[m]['success_rate'])} | {_f(p[m]['collision_rate'])} | {_f(p[m]['escalation_rate'])} | "
              f"{_f(v[m]['verification_accuracy'])} | {_f(v[m]['selection_accuracy'])} |" for m in p]
    kinds = s.get("planning_by_trial_kind", {})
    if kinds:
        lines += ["", "Success (collision) by trial kind: does some sampled plan run into a distractor?", "",
                  "| trials | n | " + " | ".join(p) + " |", "|---|---|" + "---|" * len(p)]
        lines += [f"| {kind.replace('_', ' ')} | {k['trials']} | " + " | ".join(
            f"{_f(k[m]['success_rate'])} ({_f(k[m]['collision_rate'])})" if k["trials"] else EMPTY for m in p) + " |"
            for kind, k in kinds.items()]
    det, inp, comp = d["detection"], d["inpainting"], d["compositing"]
    lines += ["", "Per-stage diagnostics (reoi)", "", "| stage | figure |", "|---|---|",
              f"| distractor detection | recall {_f(det['recall'])}, precision {_f(det['precision'])} "
              f"({det['tp']}/{det['truth']} true, {det['detected']} flagged) |",
              f"| inpainting | MAE on distractor pixels {_f(inp['mae_distractor_region'], '.1f')} "
              f"(raw observation: {_f(inp['raw_mae_distractor_region'], '.1f')}) |",
              f"| compositing | pixel accuracy {_f(comp['accuracy'], '.3f')}, occluded pixels "
              f"{_f(comp['occluded_accuracy'], '.3f')} |",
              f"| trials with a good plan | {_f(d['trials_with_a_good_plan'])} |", ""]
    lines += markdown_rows(s)
    for m in ("reoi", "oracle"):
        lines += [f"Verifier confusion ({m}; rows: simulator, columns: verdict)", "",
                  "| | " + " | ".join(VERDICT_STATUSES) + " |", "|---|" + "---|" * len(VERDICT_STATUSES)]
        lines += [f"| {t} | " + " | ".join(str(v[m]["confusion"][t][st]) for st in VERDICT_STATUSES) + " |" for t in TRUE_LABELS]
        lines.append("")
    for m in ("direct", "reoi"):
        lines += [f"Most common wrong verdicts ({m}; [simulator label])", "", "| count | reason |", "|---|---|"]
        lines += [f"| {n} | {reason} |" for reason, n in v[m]["wrong_verdict_reasons"].items()] + [""]
    return "\n".join(lines)


def print_tables(summary: dict) -> None:
    from rich.console import Console
    from rich.markdown import Markdown

    Console().print(Markdown(markdown_tables(summary)))


def _png(image: np.ndarray) -> str:
    from shared.tensors import encode_png

    return "data:image/png;base64," + encode_png(np.ascontiguousarray(image))


def _fig(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _plots(s: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    fig, ax = plt.subplots(1, 2, figsize=(9, 3))
    methods = list(s["planning"])
    x = np.arange(len(methods))
    for i, key in enumerate(("success_rate", "collision_rate")):
        ax[0].bar(x + 0.4 * i, [s["planning"][m][key] for m in methods], 0.4, label=key)
    ax[0].set_xticks(x + 0.2, methods), ax[0].set_ylim(0, 1), ax[0].legend(), ax[0].set_title("planning")
    for m in PREDICTORS:
        by = s["prediction_quality"][m]["ssim_full_by_step"]
        ax[1].plot(range(1, len(by) + 1), by, marker="o", label=m)
    ax[1].set_xlabel("step"), ax[1].set_ylabel("SSIM (full)"), ax[1].legend(), ax[1].set_title("SSIM by step")
    out.append(_fig(fig))
    plt.close(fig)
    return out


def _strip(frames: np.ndarray) -> np.ndarray:
    """frames: T,H,W,3 -> H, T*(W+2), 3 with white gaps."""
    gap = np.full((frames.shape[1], 2, 3), 255, np.uint8)
    return np.concatenate([c for f in frames[:STRIP_STEPS] for c in (f, gap)], 1)


def _trial_html(o) -> str:
    t, row = o.trial, o.row
    views = [("observation", t.observation), *((("inpainted", o.inpainted),) if o.inpainted is not None else ()),
             ("without distractors (truth)", t.clean_observation)]
    parts = [f"<h3>trial {row['index']} (seed {row['seed']}, {row['distractors']} distractors)</h3>",
             "<table class='views'><tr>" + "".join(f"<th>{name}</th>" for name, _ in views) + "</tr><tr>"
             + "".join(f"<td><img src='{_png(image)}' width=128></td>" for _, image in views) + "</tr></table><table>"]
    for m in row["methods"]:
        r = row["methods"][m]
        k = r["selected"]
        why = "escalated" if k is None else html.escape(r["reasons"][k])
        outcome = "success" if r["success"] else ("collision" if r["collision"] else ("escalated" if r["escalated"] else "failed"))
        chose = "no plan" if k is None else f"plan {k} ({html.escape(t.modes[k])})"
        parts.append(f"<tr><td><b>{m}</b></td><td>{chose}: {outcome}<br><small>{why}</small></td></tr>")
    parts.append("</table>")
    shown = sorted({r["selected"] for r in row["methods"].values() if r["selected"] is not None}) or [0]
    for k in shown:   # one table per plan: labels in their own column, so every strip starts at the same x
        strips = [("true", t.true_rgb[k]), *((mode, frames[k]) for mode, frames in o.frames.items())]
        parts.append(f"<p>plan {k} ({html.escape(t.modes[k])}, simulator: {html.escape(row['labels'][k])})</p>"
                     "<table class='strips'>" + "".join(
                         f"<tr><th>{html.escape(name)}</th><td><img src='{_png(_strip(frames))}' height=96></td></tr>"
                         for name, frames in strips) + "</table>")
    return "".join(parts)


def _md_to_html(text: str) -> str:
    """The few Markdown forms markdown_tables writes (bold line, plain lines, pipe tables) -> HTML."""
    out, rows = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            if not set(line) <= set("|-"):
                rows.append([html.escape(c.strip()) for c in line.strip("|").split("|")])
            continue
        if rows:
            out.append("<table><tr>" + "".join(f"<th>{c}</th>" for c in rows[0]) + "</tr>" + "".join(
                "<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows[1:]) + "</table>")
            rows = []
        if line:
            out.append(f"<p><b>{html.escape(line.strip('*'))}</b></p>" if line.startswith("**") else f"<h3>{html.escape(line)}</h3>")
    return "".join(out)


def write_html(folder: Path, summary: dict, outputs: list) -> Path:
    tables = _md_to_html(markdown_tables(summary))
    plots = "".join(f"<img src='{p}'>" for p in _plots(summary))
    trials = "".join(_trial_html(o) for o in outputs if o.trial is not None)
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>reoi bench</title><style>"
            f"body{{font-family:sans-serif;max-width:1100px;margin:auto}} table{{border-collapse:collapse}}"
            f"td,th{{border:1px solid #ccc;padding:3px 6px}} img{{image-rendering:pixelated}}"
            f".strips img{{display:block}} .strips td,.strips th{{border:none;padding:1px 6px}} .strips th{{text-align:right;font-weight:normal}}"
            f".views td,.views th{{border:none;padding:1px 6px;font-weight:normal;text-align:left}}"
            f"</style></head><body>"
            f"<h1>reoi bench</h1><p>{summary['system']}, {summary['wall_s']} s, trust region: "
            f"{html.escape(summary['trust_region_mode'])}</p>{tables}{plots}<h2>trials</h2>{trials}</body></html>")
    path = Path(folder) / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
