"""The TrustRegion baseline's decision (Knuth et al. 2021): direct-mode verdicts, minus untrusted plans.

`apply_trust_region(verdicts, trust)` takes the verifier's PlanVerdicts of a direct-mode rollout and
the world model's per-plan TrustResults (`RolloutRequest(return_trust=True)`), marks every plan
outside the region unsafe ("outside trust region: distance d > r"), and re-decides: the best-scoring
plan still safe is executed, none left -> escalate. Pure function, no I/O; the gateway's direct path
calls it for mode "trust_region".
"""

from __future__ import annotations

from shared.contracts import Decision, PlanVerdict, TrustResult


def outside_reason(trust: TrustResult) -> str:
    return f"outside trust region: distance {trust.distance:.3f} > r {trust.radius:.3f}"


def apply_trust_region(
    verdicts: list[PlanVerdict], trust: list[TrustResult],
) -> tuple[Decision, int | None, str, list[PlanVerdict]]:
    """verdicts: one per plan (any order, by .index), trust: per plan index ->
    (decision, selected index or None, reason, verdicts with the untrusted plans marked unsafe)."""
    if len(trust) != len(verdicts):
        raise ValueError(f"{len(trust)} trust results for {len(verdicts)} verdicts")
    out = []
    for v in verdicts:
        t = trust[v.index]
        out.append(v if t.in_region else v.model_copy(update={"status": "unsafe", "reason": outside_reason(t),
                                                               "score": 0.0, "unsafe_step": None}))
    safe = [v for v in out if v.status == "safe"]
    if not safe:
        untrusted = sum(not t.in_region for t in trust)
        return "escalate", None, f"no safe plan inside the trust region ({untrusted}/{len(trust)} outside)", out
    best = max(safe, key=lambda v: (v.score, -v.index))
    return "execute", best.index, f"plan {best.index}: {best.reason} (inside the trust region)", out
