"""False escalations in the bench JSON (issue 14 item 3): reoi escalated although a good plan existed."""

from sim.bench.runner import false_escalations


def _row(any_good: bool, reoi_escalated: bool, oracle_success: bool) -> dict:
    return {"any_good": any_good, "methods": {
        "reoi": {"escalated": reoi_escalated, "success": False},
        "oracle": {"escalated": not oracle_success, "success": oracle_success}}}


def test_false_escalations_count_good_trials_reoi_gave_up_and_those_the_oracle_won():
    rows = [
        _row(True, True, True),      # false, and the oracle succeeded
        _row(True, True, False),     # false, but the oracle failed too
        _row(False, True, False),    # no good plan: escalating was right
        _row(True, False, True),     # reoi executed
    ]
    assert false_escalations(rows) == {"false_escalations": 2, "false_escalations_vs_oracle": 1}
    assert false_escalations([]) == {"false_escalations": 0, "false_escalations_vs_oracle": 0}
