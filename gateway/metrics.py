"""What an operator sees of the gateway, beyond every app's request metrics (shared.service):

  reoi_decisions_total{mode, decision, reason, client}   every answer of /v1/select
  reoi_stage_seconds{stage, operation}                   each stage call's latency, failed calls included
  reoi_stage_errors_total{stage, operation}              stage calls that raised (unreachable, timeout,
                                                         non-2xx, a body the contract rejects)

All live in the app's own registry (`ServiceMetrics.registry`), served at /metrics. `reason` is a
short code with few values (never the free-text reason the robot reads): see `decision_reason`.
"""

from __future__ import annotations

import re

from prometheus_client import CollectorRegistry, Counter, Histogram

from shared.contracts import SelectResponse

_STAGE_FAILED = re.compile(r"^stage ([a-z_]+) failed")
STAGE_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 20, 60)


def decision_reason(answer: SelectResponse) -> str:
    """-> "selected" (execute), "stage_failed:<stage>" (an escalation because a stage failed, or the gateway
    itself) or "no_safe_plan" (the verifier found no plan safe and completing the task)."""
    if answer.decision == "execute":
        return "selected"
    reasons = {p.reason for p in answer.plans}
    failed = {m.group(1) for r in reasons if (m := _STAGE_FAILED.match(r))}
    if len(failed) == 1 and len(reasons) == 1:
        return f"stage_failed:{failed.pop()}"
    return "no_safe_plan"


class GatewayMetrics:
    def __init__(self, registry: CollectorRegistry):
        self.decisions = Counter(
            "reoi_decisions", "answers of /v1/select by mode, decision, reason code and client",
            ["mode", "decision", "reason", "client"], registry=registry)
        self.stage_latency = Histogram(
            "reoi_stage_seconds", "latency of the gateway's stage calls", ["stage", "operation"],
            registry=registry, buckets=STAGE_BUCKETS)
        self.stage_errors = Counter(
            "reoi_stage_errors", "gateway stage calls that failed", ["stage", "operation"], registry=registry)

    def count_decision(self, mode: str, answer: SelectResponse, client: str) -> None:
        self.decisions.labels(mode, answer.decision, decision_reason(answer), client).inc()
