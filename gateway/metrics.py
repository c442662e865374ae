"""What an operator sees of the gateway, beyond every app's request metrics (shared.service) and the
breakers' gauges (gateway.breakers):

  reoi_decisions_total{mode, decision, reason, client}   every answer of /v1/select; reason is its reason
                                                         code (shared.contracts.ReasonCode)
  reoi_stage_seconds{stage, operation}                   each stage call's latency, failed calls included
  reoi_stage_errors_total{stage, operation, code}        stage calls that raised, by reason code (stage_failed,
                                                         stage_unavailable, deadline, ...)

All live in the app's own registry (`ServiceMetrics.registry`), served at /metrics.
"""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Histogram

from shared.contracts import SelectResponse

STAGE_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 20, 60)
ANONYMOUS = "anonymous"  # the client label of a request no key identified


class GatewayMetrics:
    def __init__(self, registry: CollectorRegistry):
        self.decisions = Counter(
            "reoi_decisions", "answers of /v1/select by mode, decision, reason code and client",
            ["mode", "decision", "reason", "client"], registry=registry)
        self.stage_latency = Histogram(
            "reoi_stage_seconds", "latency of the gateway's stage calls", ["stage", "operation"],
            registry=registry, buckets=STAGE_BUCKETS)
        self.stage_errors = Counter(
            "reoi_stage_errors", "gateway stage calls that failed, by reason code", ["stage", "operation", "code"],
            registry=registry)

    def count_decision(self, mode: str, answer: SelectResponse, client: str | None) -> None:
        self.decisions.labels(mode, answer.decision, answer.reason_code, client or ANONYMOUS).inc()
