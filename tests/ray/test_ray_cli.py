"""`reoi ray up` and `reoi ray status` refuse what they cannot do in one line, before starting anything
(the working commands run against a real cluster in test_ray_serve.py). Skipped without the `ray` extra."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from reoi.cli import app
from reoi.stack import free_port

pytest.importorskip("ray.serve", reason="the `ray` extra is not installed (pip install '.[ray]')")


def _error_line(result) -> str:
    assert result.exit_code == 1, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    return lines[0]


def test_status_without_a_running_cluster_says_to_start_one(tmp_path, monkeypatch):
    monkeypatch.setattr("reoi.ray_stack.CLUSTER_FILE", tmp_path / "cluster.json")
    line = _error_line(CliRunner().invoke(app, ["ray", "status", "--json"]))
    assert "reoi ray up" in line and "--address" in line


def test_status_of_an_address_where_nothing_listens_fails_at_once():
    line = _error_line(CliRunner().invoke(app, ["ray", "status", "--address", f"127.0.0.1:{free_port()}"]))
    assert "no Ray cluster answers" in line


def test_up_with_a_config_that_does_not_fit_the_registry_starts_nothing(tmp_path):
    config = tmp_path / "serve_config.yaml"
    config.write_text("applications:\n  - name: gateway\n")
    line = _error_line(CliRunner().invoke(app, ["ray", "up", "--config", str(config), "--port", str(free_port())]))
    assert "registry's services" in line
