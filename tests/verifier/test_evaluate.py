"""Smoke tests of the evaluation scripts on one simulator scene (they must not rot)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

pytest.importorskip("sim.simulator")

from services.verifier import evaluate_distractors, evaluate_verifier  # noqa: E402


def test_evaluate_distractors_reports_recall_and_false_positives(tmp_path):
    dump = tmp_path / "cues.json"
    result = CliRunner().invoke(evaluate_distractors.app, [
        "--scenes", "1", "--source", "standin", "--segmentation", "gt", "--dump", str(dump),
    ])
    assert result.exit_code == 0, result.output
    assert "recall over ground-truth distractors" in result.output and "false positives" in result.output
    rows = json.loads(dump.read_text())
    assert rows and {"truth", "score", "flagged"} <= set(rows[0])


def test_evaluate_verifier_reports_both_modes():
    result = CliRunner().invoke(evaluate_verifier.app, ["--scenes", "1", "--plans", "3"])
    assert result.exit_code == 0, result.output
    assert "[direct] verification accuracy" in result.output and "[reoi] verification accuracy" in result.output


def test_calibration_pools_are_calibration_entries_of_their_kind():
    """--pool dark|tall: 40 entries of generator seeds 100-399 (calibration seeds only), the same every time."""
    import typer

    from services.verifier.evaluate_distractors import POOL_SEEDS, pool_specs
    from sim.generator import is_report_seed

    dark, tall = pool_specs("dark"), pool_specs("tall")
    assert len(dark) == len(tall) == 40 and not any(is_report_seed(s) for s in POOL_SEEDS)
    assert all("_tall_" in s.name for s in tall) and all("near_" in s.name for s in dark)
    assert [s.name for s in pool_specs("dark")] == [s.name for s in dark]
    with pytest.raises(typer.BadParameter, match="pool"):
        pool_specs("bright")
