"""One trial -> a JSON-able dict of everything measured; N trials -> the summary (`reoi bench --json`).

Per trial: the four methods' choices (sim.bench.methods) executed in the simulator, the predicted frames
of /v1/reimagine (mode direct and reoi) against the true frames, and the per-stage diagnostics:
distractor detection (flagged boxes vs true distractor boxes), inpainting error on the true distractor
pixels (inpainted observation vs the same scene rendered without distractors), compositing occlusion
correctness (sim.bench.metrics.occlusion_correctness), and each method's verdicts vs the simulator.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from shared.tensors import decode_image
from sim.bench import metrics as M
from sim.bench.methods import METHODS, Choice, Methods, select_body
from sim.bench.per_name import detection_by_name, lost_collision, summarize_by_name
from sim.bench.trials import Outcomes, Trial, make_trial
from sim.scene import FIRST_DISTRACTOR_ID

PREDICTORS = ("direct", "reoi")  # the modes whose predicted frames are scored (Table 1)


@dataclass
class TrialOutput:
    row: dict                         # JSON-able measurements
    trial: Trial | None = None        # kept for the report's frame strips (first few trials only)
    frames: dict[str, np.ndarray] = field(default_factory=dict)   # mode -> K,T,H,W,3 predicted
    inpainted: np.ndarray | None = None


def _quality(pred: np.ndarray, trial: Trial) -> dict:
    """pred: K,T,H,W,3 -> full / in-distribution SSIM and PSNR (means, and SSIM per step)."""
    truth, k, t = trial.true_rgb, *trial.true_rgb.shape[:2]
    flat_p, flat_t = pred.reshape(-1, *pred.shape[2:]), truth.reshape(-1, *truth.shape[2:])
    masks = (trial.true_instances >= FIRST_DISTRACTOR_ID).reshape(-1, *truth.shape[2:4])
    id_p, id_t = M.inpaint_out(flat_p, M.dilate_masks(masks)), M.inpaint_out(flat_t, M.dilate_masks(masks))
    s_full = M.ssim(flat_p, flat_t).reshape(k, t)
    ends, lost, visible = M.target_end_errors(pred, truth, trial.target_centroid)
    return {"target_end_error_px": float(np.mean(ends)) if ends else float("nan"),
            "target_lost_rate": lost / visible if visible else float("nan"),"ssim_full": float(s_full.mean()), "ssim_id": float(M.ssim(id_p, id_t).mean()),
            "psnr_full": float(M.psnr(flat_p, flat_t).mean()), "psnr_id": float(M.psnr(id_p, id_t).mean()),
            "ssim_full_by_step": [float(v) for v in s_full.mean(0)]}


def method_row(choice: Choice, outcomes: Outcomes) -> dict:
    """One method's row of a trial: its choice executed (outcomes: the trial's sim.bench.trials.Outcomes)."""
    good = outcomes.good
    return {
        **outcomes.execute(choice.selected), "decision": choice.decision, "selected": choice.selected,
        "statuses": choice.statuses, "reasons": choice.reasons,
        "verification_correct": M.verification_correct(choice.statuses, good).tolist(),
        "selection_correct": M.selection_correct(choice.selected, good),
        **({"trust": choice.trust} if choice.trust is not None else {}),
    }


def _diagnostics(trial: Trial, reoi: Choice, composited: np.ndarray, inpainted: np.ndarray | None) -> dict:
    ids = trial.distractor_ids()
    det = M.detection_counts([d["bbox"] for d in reoi.distractors], [M.mask_bbox(trial.obs_instances == i) for i in ids])
    mask = trial.distractor_mask
    after = trial.observation if inpainted is None else inpainted
    by_name = detection_by_name(trial, [d["bbox"] for d in reoi.distractors])
    out = {"detection": det, "inpainted": inpainted is not None, "by_name": by_name,
           "lost_collision": lost_collision(trial, reoi.selected, by_name["matched_names"]),
           "inpaint_mae_distractor": M.masked_abs_error(after, trial.clean_observation, mask),
           "raw_mae_distractor": M.masked_abs_error(trial.observation, trial.clean_observation, mask),
           "timings_ms": reoi.timings_ms}
    if inpainted is not None and det["matched"]:  # layers composited back: who is in front, pixel by pixel,
        found = np.isin(trial.obs_instances, [ids[j] for j in det["matched"]])  # on the detected distractors
        out["occlusion"] = M.occlusion_correctness(
            composited.reshape(-1, *composited.shape[2:]), trial.observation, found,
            (trial.true_instances >= FIRST_DISTRACTOR_ID).reshape(-1, *mask.shape))
    return out


async def run_trial(index: int, seed: int, specs, plans: int, horizon: int, methods: Methods, keep: bool,
                    trial_maker=make_trial) -> TrialOutput:
    """`trial_maker`: the embodiment's make_trial (sim.embodiments; default the kitchen's)."""
    trial = trial_maker(index, seed, specs, plans, horizon)
    choices = await methods.run(trial)
    frames, inpainted = {}, None
    for mode in PREDICTORS:
        body = {k: v for k, v in select_body(trial, mode).items()}
        answer = await methods.system.reimagine(body)
        frames[mode] = answer.frames.to_numpy("frames")
        if mode == "reoi" and answer.inpainted_observation:
            inpainted = decode_image(answer.inpainted_observation, field="inpainted_observation")
    row = {
        "index": index, "seed": seed, "distractors": len(trial.distractor_ids()), "modes": trial.modes,
        "labels": [trial.label(k) for k in range(len(trial.plans))], "any_good": bool(trial.good.any()),
        "hits_distractor": trial.hits_distractor.tolist(),
        "methods": {m: method_row(choices[m], trial.outcomes) for m in METHODS if m in choices},
        "quality": {mode: _quality(frames[mode], trial) for mode in PREDICTORS},
        "diagnostics": _diagnostics(trial, choices["reoi"], frames["reoi"], inpainted),
    }
    return TrialOutput(row, trial if keep else None, frames if keep else {}, inpainted if keep else None)


def _mean(values) -> float:
    values = [v for v in values if v is not None and not (isinstance(v, float) and np.isnan(v))]
    return float(np.mean(values)) if values else float("nan")


def _by_trial_kind(rows: list[dict], methods: list[str]) -> dict:
    """Success and collision per method, over the trials where some plan runs into a distractor and the rest."""
    out = {}
    for kind, in_the_way in (("distractor_in_the_way", True), ("no_distractor_in_the_way", False)):
        chosen = [r for r in rows if any(r["hits_distractor"]) == in_the_way]
        out[kind] = {"trials": len(chosen), **{
            m: {"success_rate": _mean([r["methods"][m]["success"] for r in chosen]),
                "collision_rate": _mean([r["methods"][m]["collision"] for r in chosen])} for m in methods}}
    return out


def false_escalations(rows: list[dict]) -> dict[str, int]:
    """Trials where reoi escalated although some plan was good (the simulator's truth), and of those the ones where
    the oracle (true frames, the same verifier) executed a plan that succeeded: what reoi's doubt cost."""
    rows = [r for r in rows if "reoi" in r["methods"]]
    escalated = [r for r in rows if r["any_good"] and r["methods"]["reoi"]["escalated"]]
    return {"false_escalations": len(escalated),
            "false_escalations_vs_oracle": sum(bool(r["methods"].get("oracle", {}).get("success")) for r in escalated)}


def method_figures(rows: list[dict], reasons: int = 6) -> tuple[dict, dict]:
    """rows: trial rows ("labels", "methods": method -> method_row) -> (planning: per method success / collision /
    escalation rate, verifier: per method its `reasons` most common wrong verdicts, verification and selection
    accuracy, confusion), over the methods every row has."""
    planning, verifier_by = {}, {}
    for m in [m for m in METHODS if all(m in r["methods"] for r in rows)]:
        mr = [r["methods"][m] for r in rows]
        planning[m] = {"success_rate": _mean([x["success"] for x in mr]), "collision_rate": _mean([x["collision"] for x in mr]),
                       "escalation_rate": _mean([x["escalated"] for x in mr])}
        labels = [lab for r in rows for lab in r["labels"]]
        statuses = [s for x in mr for s in x["statuses"]]
        wrong = Counter(re.sub(r"\d+(\.\d+)?", "#", x["reasons"][k]) + f" [{r['labels'][k]}]" for r, x in zip(rows, mr)
                        for k, ok in enumerate(x["verification_correct"]) if not ok)
        verifier_by[m] = {"wrong_verdict_reasons": dict(wrong.most_common(reasons)), "verification_accuracy": _mean([c for x in mr for c in x["verification_correct"]]),
                          "selection_accuracy": _mean([x["selection_correct"] for x in mr]),
                          "confusion": M.confusion(labels, statuses)}
    return planning, verifier_by


def summarize(rows: list[dict], seed: int, distractors_file: str, plans: int, horizon: int) -> dict:
    """The `--json` document (the issue's keys, plus per-method verifier figures and diagnostics)."""
    n = len(rows)
    planning, verifier_by = method_figures(rows)
    by_kind = _by_trial_kind(rows, list(planning))
    quality = {mode: {key: _mean([r["quality"][mode][key] for r in rows])
                      for key in ("ssim_full", "ssim_id", "psnr_full", "psnr_id", "target_end_error_px", "target_lost_rate")}
               for mode in PREDICTORS}
    for mode in PREDICTORS:
        quality[mode]["ssim_full_by_step"] = [float(v) for v in np.mean([r["quality"][mode]["ssim_full_by_step"] for r in rows], 0)]
    diag = [r["diagnostics"] for r in rows]
    det = {k: sum(d["detection"][k] for d in diag) for k in ("tp", "detected", "truth")}
    occl = {k: sum(d.get("occlusion", {}).get(k, 0) for d in diag) for k in ("correct", "pixels", "occluded_correct", "occluded")}
    diagnostics = {
        "detection": {**det, "recall": det["tp"] / det["truth"] if det["truth"] else float("nan"),
                      "precision": det["tp"] / det["detected"] if det["detected"] else float("nan"),
                      "trials_with_any_detection": _mean([d["detection"]["detected"] > 0 for d in diag])},
        "inpainting": {"mae_distractor_region": _mean([d["inpaint_mae_distractor"] for d in diag if d["inpainted"]]),
                       "raw_mae_distractor_region": _mean([d["raw_mae_distractor"] for d in diag])},
        "compositing": {**occl, "accuracy": occl["correct"] / occl["pixels"] if occl["pixels"] else float("nan"),
                        "occluded_accuracy": occl["occluded_correct"] / occl["occluded"] if occl["occluded"] else float("nan")},
        **summarize_by_name(diag),
        **false_escalations(rows),
        "trials_with_a_good_plan": _mean([r["any_good"] for r in rows]),
        "mean_timings_ms": {k: _mean([d["timings_ms"].get(k) for d in diag]) for k in sorted({k for d in diag for k in d["timings_ms"]})},
    }
    return {
        "trials": n, "seed": seed, "distractors_file": distractors_file, "plans": plans, "horizon": horizon,
        "prediction_quality": quality, "planning": planning, "planning_by_trial_kind": by_kind,
        "verifier": {k: verifier_by["reoi"][k] for k in ("verification_accuracy", "selection_accuracy")},
        "verifier_by_method": verifier_by, "diagnostics": diagnostics,
    }
