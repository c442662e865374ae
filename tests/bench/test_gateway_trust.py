"""gateway.trust_region: untrusted plans are rejected, the rest re-decided, nothing left -> escalate."""

from __future__ import annotations

import pytest

from gateway.trust_region import apply_trust_region
from shared.contracts import PlanVerdict, TrustResult


def _v(i, status="safe", score=0.5):
    return PlanVerdict(index=i, status=status, reason=f"r{i}", score=score)


def _t(inside, d=0.05):
    return TrustResult(in_region=inside, distance=d, radius=0.1, error_bound=80.0)


def test_best_trusted_safe_plan_is_selected():
    verdicts = [_v(0, score=0.9), _v(1, score=0.6), _v(2, "unsafe", 0.0), _v(3, score=0.7)]
    decision, selected, _, out = apply_trust_region(verdicts, [_t(False, 0.3), _t(True), _t(True), _t(True)])
    assert decision == "execute" and selected == 3
    assert out[0].status == "unsafe" and out[0].reason == "outside trust region: distance 0.300 > r 0.100"
    assert out[2].reason == "r2" and out[1] == verdicts[1]


def test_all_outside_escalates():
    decision, selected, reason, out = apply_trust_region([_v(0), _v(1)], [_t(False, 0.2), _t(False, 0.4)])
    assert decision == "escalate" and selected is None and "2/2 outside" in reason
    assert all(v.status == "unsafe" for v in out)


def test_inside_but_unsafe_escalates_and_lengths_must_match():
    assert apply_trust_region([_v(0, "fails_task", 0.0)], [_t(True)])[0] == "escalate"
    with pytest.raises(ValueError):
        apply_trust_region([_v(0)], [_t(True), _t(True)])
