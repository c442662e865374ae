"""Per distractor name: was it detected, and which stage lost each collision ReOI did not prevent (issue 14 item 5).

Detection per name: a true distractor matched by a flagged box (metrics.detection_counts, IoU >= DETECTION_IOU) is a
true positive of its name; a flagged box that matches no distractor counts against the name of the true box it
overlaps most (`false_near`), or against no name when it overlaps none (`false_elsewhere`). So
precision(name) = tp / (tp + false_near), recall(name) = tp / truth.

A missed collision: ReOI executed a plan that collides. The stage that lost it, in the order they run:
  distractors - it ran into a novel distractor that was not identified (so the world model could blur it away;
                with several distractors of that name, one of them was not);
  verify      - the distractor was identified (inpainted, reinserted as a layer) and the plan still passed,
                or it ran into one of the scene's own objects.
"""

from __future__ import annotations

from collections import Counter

from sim.bench import metrics as M


def name_of(trial, instance_id: int) -> str:
    return next(i.name for i in trial.sim.instance_table if i.id == instance_id)


def detection_by_name(trial, flagged_boxes: list[list[int]]) -> dict:
    """-> dict(per_name: {name: {truth, tp, false_near}}, false_elsewhere, matched_names: [name])."""
    ids = trial.distractor_ids()
    truth = [M.mask_bbox(trial.obs_instances == i) for i in ids]
    det = M.detection_counts(flagged_boxes, truth)
    per: dict[str, dict[str, int]] = {}
    for i in ids:
        per.setdefault(name_of(trial, i), {"truth": 0, "tp": 0, "false_near": 0})["truth"] += 1
    matched = [name_of(trial, ids[j]) for j in det["matched"]]
    for name in matched:
        per[name]["tp"] += 1
    false_elsewhere = 0
    for box in _unmatched(flagged_boxes, truth):
        overlaps = [(M.bbox_iou(box, t), j) for j, t in enumerate(truth)]
        best = max(overlaps, default=(0.0, -1))
        if best[0] > 0:
            per[name_of(trial, ids[best[1]])]["false_near"] += 1
        else:
            false_elsewhere += 1
    return {"per_name": per, "false_elsewhere": false_elsewhere, "matched_names": matched}


def _unmatched(boxes: list[list[int]], truth: list[list[int]]) -> list[list[int]]:
    """The flagged boxes detection_counts' greedy matching leaves without a true distractor (same order)."""
    free, left = list(range(len(truth))), []
    for box in boxes:
        best = max([(M.bbox_iou(box, truth[j]), j) for j in free], default=(0.0, -1))
        if best[0] >= M.DETECTION_IOU:
            free.remove(best[1])
        else:
            left.append(box)
    return left


def lost_collision(trial, selected: int | None, matched_names: list[str]) -> dict | None:
    """ReOI's executed plan collided -> dict(stage, with: [names]); else None."""
    if selected is None or not trial.records[selected].collision:
        return None
    hit = list(trial.records[selected].collided_with)
    # the simulator names what was hit, not which instance: with two distractors of one name (three checker crates)
    # and only one of them identified, the detector is held to have lost it
    present, found = Counter(name_of(trial, i) for i in trial.distractor_ids()), Counter(matched_names)
    missed = [n for n in hit if n in present and found[n] < present[n]]
    return {"stage": "distractors" if missed else "verify", "with": hit}


def summarize_by_name(diagnostics: list[dict]) -> dict:
    """Trial diagnostics (each with by_name and lost_collision) -> the --json document's per-name part."""
    per: dict[str, dict[str, int]] = {}
    for d in diagnostics:
        for name, c in d["by_name"]["per_name"].items():
            acc = per.setdefault(name, {"truth": 0, "tp": 0, "false_near": 0})
            for k in acc:
                acc[k] += c[k]
    rows = {name: {**c, "recall": c["tp"] / c["truth"] if c["truth"] else float("nan"),
                   "precision": c["tp"] / (c["tp"] + c["false_near"]) if c["tp"] + c["false_near"] else float("nan")}
            for name, c in sorted(per.items())}
    lost = [d["lost_collision"] for d in diagnostics if d.get("lost_collision")]
    return {"detection_by_name": rows, "false_detections_elsewhere": sum(d["by_name"]["false_elsewhere"] for d in diagnostics),
            "missed_collisions": {"count": len(lost), "by_stage": dict(Counter(x["stage"] for x in lost)),
                                  "with": dict(Counter(n for x in lost for n in x["with"]))}}


def markdown_rows(summary: dict) -> list[str]:
    d = summary["diagnostics"]
    if "detection_by_name" not in d:
        return []
    lines = ["Detection per distractor name (reoi)", "", "| distractor | true | detected | recall | precision |",
             "|---|---|---|---|---|"]
    lines += [f"| {name} | {c['truth']} | {c['tp']} | {c['recall']:.2f} | {c['precision']:.2f} |"
              for name, c in d["detection_by_name"].items()]
    lost = d["missed_collisions"]
    stages = ", ".join(f"{stage} {n}" for stage, n in sorted(lost["by_stage"].items())) or "none"
    lines += ["", f"Flagged boxes near no distractor: {d['false_detections_elsewhere']}. "
              f"Collisions ReOI executed: {lost['count']} (lost at: {stages}). "
              f"False escalations (ReOI escalated, a good plan existed): {d.get('false_escalations', 'n/a')}; "
              f"of them the oracle executed a successful plan: {d.get('false_escalations_vs_oracle', 'n/a')}.", ""]
    return lines
