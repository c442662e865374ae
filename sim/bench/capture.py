"""Capture what the verifier was asked in `reoi bench` trials, so that its settings can be replayed offline.

Runs the bench's methods (sim.bench.methods) in process on `RecordingStages`, which keep every POST /v1/verify
request the gateway sent and its answer under the method that caused it (direct and reoi through the gateway,
oracle directly); /v1/reimagine is not called (it scores frames, not plans). A capture folder holds:

  capture.json       spec, distractor file, seed, K, T, trials, and the live run's planning figures
  trial_NNN.json     index, scene seed, the simulator's outcomes per plan (sim.bench.trials.Outcomes), sampler
                     modes, and per method: the live choice and, where the verifier was called, the request's
                     JSON part ("request": instruction, instances K x T lists, static layers' ids and labels) and
                     the verifier's answer ("answer": VerifyResponse)
  trial_NNN.npz      the requests' arrays, per method M: M.frames K,T,H,W,3 uint8 (where sent), M.id_maps K,T,H,W,
                     M.depth K,T,H,W float32, M.static.N.mask H,W uint8, M.static.N.depth H,W float32

Nothing here names a spec: any embodiment's bench trials can be captured (sim.embodiments).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gateway.local import LocalStages
from shared.contracts import Instance, StaticLayer, VerifyRequest, VerifyResponse
from shared.tensors import encode_array
from sim.bench.methods import Choice, Methods
from sim.bench.runner import false_escalations, method_figures, method_row
from sim.bench.trials import Outcomes, trial_seeds

CAPTURE_FILE = "capture.json"


def request_parts(request: VerifyRequest, method: str) -> tuple[dict, dict[str, np.ndarray]]:
    """-> (the request's JSON part, its arrays keyed "METHOD.NAME")."""
    arrays = {f"{method}.{name}": getattr(request, name).to_numpy(name) for name in ("frames", "id_maps", "depth")
              if getattr(request, name) is not None}   # frames: only for a verifier that reads them
    for n, layer in enumerate(request.static_layers):
        arrays[f"{method}.static.{n}.mask"] = layer.mask.to_numpy("mask")
        arrays[f"{method}.static.{n}.depth"] = layer.depth.to_numpy("depth")
    meta = {"instruction": request.instruction,
            "instances": [[[i.model_dump() for i in step] for step in plan] for plan in request.instances],
            "static_layers": [{"id": layer.id, "label": layer.label} for layer in request.static_layers]}
    return meta, arrays


def request_from_parts(meta: dict, arrays, method: str) -> VerifyRequest:
    """The inverse of request_parts: the same request, array for array."""
    def tensor(name: str):
        return encode_array(np.ascontiguousarray(arrays[f"{method}.{name}"]))

    frames = tensor("frames") if f"{method}.frames" in arrays else None
    return VerifyRequest(
        instruction=meta["instruction"], frames=frames, id_maps=tensor("id_maps"), depth=tensor("depth"),
        instances=[[[Instance(**i) for i in step] for step in plan] for plan in meta["instances"]],
        static_layers=[StaticLayer(id=layer["id"], label=layer["label"], mask=tensor(f"static.{n}.mask"),
                                   depth=tensor(f"static.{n}.depth")) for n, layer in enumerate(meta["static_layers"])],
    )


class RecordingStages(LocalStages):
    """LocalStages that keep each verify call's (request, answer) in `.calls`, under the method named in `.method`."""

    def __init__(self, settings):
        super().__init__(settings)
        self.method: str | None = None
        self.calls: dict[str, tuple[VerifyRequest, VerifyResponse]] = {}

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        answer = await super().verify(request)
        self.calls[self.method] = (request, answer)
        return answer


class RecordingSystem:
    """A sim.bench.client.LocalSystem on RecordingStages, telling them which method each call belongs to."""

    name = "in-process (recording)"

    def __init__(self, system):
        self.system, self.stages = system, system.stages

    async def select(self, body: dict[str, Any]):
        self.stages.method = body["mode"]
        return await self.system.select(body)

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        self.stages.method = "oracle"    # the only method that asks the verifier directly
        return await self.system.verify(request)

    async def reimagine(self, body: dict[str, Any]):
        return await self.system.reimagine(body)

    async def rollout(self, request):
        return await self.system.rollout(request)

    async def aclose(self) -> None:
        await self.system.aclose()


@dataclass
class CapturedTrial:
    index: int
    seed: int
    outcomes: Outcomes
    live: dict[str, Choice]                  # method -> the choice the live run made
    requests: dict[str, VerifyRequest]       # method -> what the verifier was asked (methods that asked it)
    answers: dict[str, VerifyResponse]       # method -> what it answered then


def trial_row(outcomes: Outcomes, choices: dict[str, Choice]) -> dict:
    """The part of the bench's trial row that its planning figures read (sim.bench.runner.method_figures)."""
    good = outcomes.good
    return {"labels": [outcomes.label(k) for k in range(len(good))], "any_good": bool(good.any()),
            "methods": {m: method_row(c, outcomes) for m, c in choices.items()}}


def planning_summary(rows: list[dict]) -> dict:
    """The bench's planning figures of trial rows: per method rates and verifier figures, false escalations."""
    planning, verifier = method_figures(rows, reasons=20)
    return {"trials": len(rows), "planning": planning, "verifier_by_method": verifier, **false_escalations(rows)}


def save_trial(folder: Path, trial: CapturedTrial, modes: list[str]) -> None:
    arrays, methods = {}, {}
    for m, choice in trial.live.items():
        methods[m] = {"choice": dataclasses.asdict(choice)}
        if m in trial.requests:
            meta, part = request_parts(trial.requests[m], m)
            arrays.update(part)
            methods[m].update(request=meta, answer=trial.answers[m].model_dump())
    stem = folder / f"trial_{trial.index:03d}"
    np.savez_compressed(stem.with_suffix(".npz"), **arrays)
    stem.with_suffix(".json").write_text(json.dumps(
        {"index": trial.index, "seed": trial.seed, "modes": modes, "outcomes": dataclasses.asdict(trial.outcomes),
         "methods": methods}) + "\n")


def load_trials(folder: Path):
    """Yields the folder's CapturedTrials in index order."""
    for path in sorted(folder.glob("trial_*.json")):
        meta = json.loads(path.read_text())
        with np.load(path.with_suffix(".npz")) as arrays:
            methods = meta["methods"]
            yield CapturedTrial(
                index=meta["index"], seed=meta["seed"], outcomes=Outcomes(**meta["outcomes"]),
                live={m: Choice(**x["choice"]) for m, x in methods.items()},
                requests={m: request_from_parts(x["request"], arrays, m) for m, x in methods.items() if "request" in x},
                answers={m: VerifyResponse(**x["answer"]) for m, x in methods.items() if "answer" in x})


def read_capture(folder: Path) -> dict:
    return json.loads((folder / CAPTURE_FILE).read_text())


async def capture_trials(system, out: Path, trials: int, seed: int, distractors: Path, plans: int, horizon: int,
                         trial_maker, trust_missing: str | None, about: dict, progress: bool = True) -> dict:
    """Runs `trials` bench trials (trial seeds from `seed`, as `reoi bench`) on `system` (a LocalSystem on
    RecordingStages), writes the capture folder `out` and returns capture.json's content (`about`: spec etc.)."""
    from tqdm import tqdm

    from sim.distractor_spec import load_distractors

    out.mkdir(parents=True, exist_ok=True)
    recording = RecordingSystem(system)
    methods, rows = Methods(recording), []
    methods.trust_missing = trust_missing
    specs = load_distractors(distractors)
    try:
        for i, s in enumerate(tqdm(trial_seeds(seed, trials), desc="trials", disable=not progress)):
            trial = trial_maker(i, s, specs, plans, horizon)
            recording.stages.calls.clear()
            choices = await methods.run(trial)
            calls = recording.stages.calls
            captured = CapturedTrial(i, s, trial.outcomes, choices, {m: c[0] for m, c in calls.items()},
                                     {m: c[1] for m, c in calls.items()})
            save_trial(out, captured, trial.modes)
            rows.append(trial_row(trial.outcomes, choices))
    finally:
        await recording.aclose()
    summary = {**about, "seed": seed, "distractors_file": str(distractors), "plans": plans, "horizon": horizon,
               "live": planning_summary(rows)}
    (out / CAPTURE_FILE).write_text(json.dumps(summary, indent=1) + "\n")
    return summary
