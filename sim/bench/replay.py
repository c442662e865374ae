"""Replay captured verifier requests (sim.bench.capture) through the verifier with other settings.

The geometric backend runs in process on each captured request of the methods that asked the verifier (direct,
reoi, oracle); a method's other choices (trust_region: the gateway changes the verifier's verdicts after it
answers; a request the gateway escalated before asking) keep the live run's choice. Each choice is scored by the
trial's captured outcomes, so the figures are the bench's planning figures (sim.bench.capture.planning_summary)
for the new settings: replaying a capture with its own spec gives the live run's figures and verdicts exactly.

Settings: the spec's `verifier` section (the capture's spec, or another spec file), with `overrides` on its
`geometry` fields (GeometryConfig, in the spec's reference pixels, scaled as the spec's own values are). The
distractor settings (DistractorConfig) act on /v1/distractors, before the world model runs: a change there needs a
new capture, so an override naming one is refused.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from services.verifier.backends.geometric import GeometricBackend
from services.verifier.config import DistractorConfig, GeometryConfig, configs_from_spec
from services.verifier.serving import VerifierServing
from shared.spec import TaskSpec, load_spec
from sim.bench.capture import CapturedTrial, load_trials, planning_summary, read_capture, trial_row
from sim.bench.methods import from_verify

REPLAYED = ("direct", "reoi", "oracle")


def parse_overrides(pairs: list[str]) -> dict:
    """["block_hold=false", "w_clearance=0.5"] -> {"block_hold": False, "w_clearance": 0.5} (values read as YAML);
    ValueError for a malformed pair, a name that is no GeometryConfig field, or a DistractorConfig one."""
    geometry = {f.name for f in dataclasses.fields(GeometryConfig)}
    distractor = {f.name for f in dataclasses.fields(DistractorConfig)}
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"expected NAME=VALUE, got {pair!r}")
        if name not in geometry:
            why = ("acts on /v1/distractors, before the world model: capture again with that spec" if name in distractor
                   else "is no GeometryConfig field")
            raise ValueError(f"{name} {why}")
        out[name] = yaml.safe_load(value)
    return out


def replay_verifier(spec: TaskSpec, overrides: dict | None = None) -> VerifierServing:
    """The geometric verifier of `spec`, its geometry fields replaced by `overrides` before pixel scaling."""
    verifier = spec.verifier.model_copy(update={"geometry": {**dict(spec.verifier.geometry), **(overrides or {})}})
    config = configs_from_spec(spec.model_copy(update={"verifier": verifier}))
    return VerifierServing(GeometricBackend(*config, task_rule=spec.verifier.task_rule), spec)


def replay_trial(trial: CapturedTrial, verifier: VerifierServing) -> tuple[dict, dict]:
    """-> (method -> Choice: the verifier's answer to each replayed method's captured request, else the live choice;
    method -> that VerifyResponse)."""
    answers = {m: verifier.verify(trial.requests[m]) for m in REPLAYED if m in trial.requests}
    return {**trial.live, **{m: from_verify(a) for m, a in answers.items()}}, answers


def capture_spec(folder: Path) -> TaskSpec:
    """The spec a capture was taken with (capture.json's `spec`: a name in specs/ or a path)."""
    return load_spec(read_capture(folder)["spec"])


def replay(folders: list[Path], spec: TaskSpec | None = None, overrides: dict | None = None) -> dict:
    """-> {"folders": [...], "overrides": ..., "total": planning_summary of every trial, "by_folder": [...],
    "changes": per trial whose reoi choice differs from the live one, "same_verdicts": replayed answers equal to
    the captured ones}."""
    verifiers: dict[str, VerifierServing] = {}
    all_rows, by_folder, changes, same, answered = [], [], [], 0, 0
    for folder in folders:
        chosen = spec or capture_spec(folder)
        verifier = verifiers.setdefault(chosen.name, replay_verifier(chosen, overrides))
        rows = []
        for trial in load_trials(folder):
            choices, answers = replay_trial(trial, verifier)
            answered += len(answers)
            same += sum(answer == trial.answers[m] for m, answer in answers.items())
            rows.append(trial_row(trial.outcomes, choices))
            live, now = trial.live["reoi"], choices["reoi"]
            if (live.selected, live.statuses) != (now.selected, now.statuses):
                changes.append({"folder": folder.name, "trial": trial.index, "labels": rows[-1]["labels"],
                                "live": [live.selected, live.statuses], "now": [now.selected, now.statuses],
                                "success": [trial.outcomes.execute(live.selected)["success"],
                                            trial.outcomes.execute(now.selected)["success"]]})
        all_rows += rows
        by_folder.append({"folder": str(folder), **planning_summary(rows)})
    return {"folders": [str(f) for f in folders], "overrides": overrides or {}, "total": planning_summary(all_rows),
            "by_folder": by_folder, "changes": changes, "same_verdicts": [same, answered]}


def markdown(result: dict) -> str:
    """The replay's figures as Markdown: per folder and in all, per method, then reoi's wrong verdicts."""
    lines = ["| capture | method | success | collision | escalation | verification acc. | false escalations |",
             "|---|---|---|---|---|---|---|"]
    for name, s in [(Path(f["folder"]).name, f) for f in result["by_folder"]] + [("all", result["total"])]:
        for m, p in s["planning"].items():
            v = s["verifier_by_method"][m]
            lines.append(f"| {name} ({s['trials']}) | {m} | {p['success_rate']:.3f} | {p['collision_rate']:.3f} | "
                         f"{p['escalation_rate']:.3f} | {v['verification_accuracy']:.3f} | "
                         f"{s['false_escalations'] if m == 'reoi' else ''} |")
    lines += ["", "reoi's wrong verdicts (all captures; [simulator label])", "", "| count | reason |", "|---|---|"]
    lines += [f"| {n} | {reason} |" for reason, n in result["total"]["verifier_by_method"]["reoi"]["wrong_verdict_reasons"].items()]
    same, answered = result["same_verdicts"]
    lines += ["", f"{same} of {answered} replayed answers equal the captured ones; reoi's choice changed in "
              f"{len(result['changes'])} trials"]
    return "\n".join(lines)
