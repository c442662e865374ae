"""How each benchmark method picks a plan for one trial: direct, trust_region, reoi, oracle.

Every method answers a `Choice`: the decision, the selected plan and one (status, reason) per plan.
`oracle` sends the verifier the simulator's TRUE future frames, instance layers and depth (distractors
included as `object` instances, so no static layers), i.e. the verifier's ceiling with a perfect world
model. `trust_region` asks the gateway for mode "trust_region".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.contracts import DEFAULT_INSTRUCTION, Instance, SelectResponse, VerifyRequest, VerifyResponse
from shared.tensors import encode_array, encode_png
from sim.bench.client import System
from sim.bench.trials import Trial

METHODS = ("direct", "trust_region", "reoi", "oracle")


@dataclass
class Choice:
    decision: str
    selected: int | None
    statuses: list[str]
    reasons: list[str]
    scores: list[float]
    distractors: list[dict] = field(default_factory=list)   # boxes the gateway flagged (reoi)
    timings_ms: dict[str, float] = field(default_factory=dict)
    trust: list[dict] | None = None                          # per plan TrustResult (trust_region)


def select_body(trial: Trial, mode: str) -> dict:
    return {"observation": encode_png(trial.observation), "proprio": trial.proprio,
            "plans": np.round(trial.plans.astype(np.float64), 5).tolist(), "mode": mode}


def _from_select(answer: SelectResponse) -> Choice:
    plans = sorted(answer.plans, key=lambda p: p.index)
    return Choice(answer.decision, answer.selected, [p.status for p in plans], [p.reason for p in plans],
                  [p.score for p in plans], [d.model_dump() for d in answer.distractors], dict(answer.timings_ms))


def from_verify(answer: VerifyResponse) -> Choice:
    """The verifier's answer as a method's choice (the oracle's; a replayed request's, sim.bench.replay)."""
    verdicts = sorted(answer.verdicts, key=lambda v: v.index)
    return Choice(answer.decision, answer.selected, [v.status for v in verdicts], [v.reason for v in verdicts],
                  [v.score for v in verdicts])


def _instances(id_map: np.ndarray, table: dict[int, tuple[str, str]]) -> list[Instance]:
    out = []
    for iid in np.unique(id_map[id_map > 0]):
        ys, xs = np.nonzero(id_map == iid)
        name, label = table[int(iid)]
        out.append(Instance(id=int(iid), label=label, name=name, score=1.0, area=int(xs.size),
                            bbox=[int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]))
    return out


def oracle_request(trial: Trial) -> VerifyRequest:
    """The verifier's request built from the simulator's true futures (K,T frames, layers, depth)."""
    table = {i.id: (i.name, i.label) for i in trial.sim.instance_table}
    return VerifyRequest(
        instruction=DEFAULT_INSTRUCTION, frames=encode_array(trial.true_rgb), id_maps=encode_array(trial.true_instances),
        instances=[[_instances(frame, table) for frame in plan] for plan in trial.true_instances],
        depth=encode_array(trial.true_depth),
    )


class Methods:
    """Runs the four methods of one trial against `system` (remembers whether mode trust_region exists)."""

    def __init__(self, system: System):
        self.system = system
        self.trust_mode_supported: bool | None = None
        self.trust_missing: str | None = None   # why trust_region is left out (no region beside the checkpoint)

    async def run(self, trial: Trial) -> dict[str, Choice]:
        """-> a Choice per method of METHODS (trust_region left out when the world model has no region)."""
        direct = _from_select(await self.system.select(select_body(trial, "direct")))
        out = {"direct": direct}
        if self.trust_missing is None:
            try:
                out["trust_region"] = await self.trust_region(trial, direct)
            except Exception as exc:  # noqa: BLE001 - only a missing region is tolerated, anything else re-raised
                if "trust region" not in str(exc):
                    raise
                self.trust_missing = str(exc)
        out["reoi"] = _from_select(await self.system.select(select_body(trial, "reoi")))
        out["oracle"] = await self.oracle(trial)
        return out

    async def oracle(self, trial: Trial) -> Choice:
        return from_verify(await self.system.verify(oracle_request(trial)))

    async def trust_region(self, trial: Trial, direct: Choice) -> Choice:
        choice = _from_select(await self.system.select(select_body(trial, "trust_region")))
        self.trust_mode_supported = True
        missing = [r for r in choice.reasons if "no trust region" in r]
        if missing:  # the gateway failed closed because the world model has no region
            raise RuntimeError(missing[0])
        return choice
