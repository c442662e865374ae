"""The CLI's basics: --version, help for every option, and errors as one line without a traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import typer.main
from typer.testing import CliRunner

from reoi.cli import app
from reoi.errors import CliError, explain
from reoi.stack import free_port
from shared.settings import REPO_ROOT

BUILTIN = {"help", "install_completion", "show_completion"}


def _commands(command, path):
    for name, sub in (getattr(command, "commands", None) or {}).items():
        yield from _commands(sub, [*path, name])
    yield " ".join(path), command


def _lines(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.strip()]


def test_version_is_the_package_version():
    from importlib.metadata import version

    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0 and result.output.strip() == f"reoi {version('reoi')}"


def test_every_command_and_option_has_help():
    missing = [f"{path} {param.name}" for path, command in _commands(typer.main.get_command(app), ["reoi"])
               for param in command.params
               if param.name not in BUILTIN and not (getattr(param, "help", None) or "").strip()]
    missing += [path for path, command in _commands(typer.main.get_command(app), ["reoi"]) if not (command.help or "").strip()]
    assert not missing, f"no help text: {missing}"


def test_help_text_keeps_its_brackets_out_of_rich_markup():
    # typer renders help as rich markup, which silently drops "[...]"; write "(default: ...)" instead
    bracketed = [f"{path} {param.name}" for path, command in _commands(typer.main.get_command(app), ["reoi"])
                 for param in command.params if "[" in (getattr(param, "help", None) or "")]
    assert not bracketed, bracketed


def _one_error_line(result) -> str:
    lines = _lines(result.output)
    assert result.exit_code != 0, result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    return lines[0]


def test_a_missing_file_is_one_line(tmp_path):
    result = CliRunner().invoke(app, ["sim", "preview", "--distractors", str(tmp_path / "nope.json"),
                                      "--out", str(tmp_path / "p.png")])
    line = _one_error_line(result)
    assert result.exit_code == 1 and "nope.json" in line and "check the path" in line


def test_a_missing_option_value_file_is_a_usage_line(tmp_path):
    line = _one_error_line(CliRunner().invoke(app, ["bench", "--distractors", str(tmp_path / "nope.json")]))
    assert "--distractors" in line and "bench --help" in line


def test_a_bad_option_is_one_line():
    result = CliRunner().invoke(app, ["bench", "--trails", "3"])
    line = _one_error_line(result)
    assert result.exit_code == 2 and "--trials" in line


@pytest.mark.slow
def test_an_unreachable_gateway_is_one_line(tmp_path):
    url = f"http://127.0.0.1:{free_port()}"
    result = CliRunner().invoke(app, ["bench", "--gateway", url, "--trials", "1", "--plans", "2", "--no-progress",
                                      "--report", str(tmp_path)])
    line = _one_error_line(result)
    assert f"nothing is listening at {url}" in line and "reoi up" in line


def test_debug_keeps_the_traceback(tmp_path):
    result = CliRunner().invoke(app, ["--debug", "sim", "preview", "--distractors", str(tmp_path / "nope.json"),
                                      "--out", str(tmp_path / "p.png")])
    assert result.exit_code == 1 and isinstance(result.exception, FileNotFoundError)


def test_the_console_script_prints_no_traceback(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT), "REOI_LOG_LEVEL": "info"}
    run = subprocess.run([sys.executable, "-m", "reoi.cli", "sim", "preview", "--distractors", "nope.json",
                          "--out", str(tmp_path / "p.png")], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 1 and run.stdout == ""
    assert _lines(run.stderr) == [_lines(run.stderr)[0]] and run.stderr.startswith("error: no such file"), run.stderr
    debug = subprocess.run([sys.executable, "-m", "reoi.cli", "sim", "preview", "--distractors", "nope.json",
                            "--out", str(tmp_path / "p.png")], cwd=tmp_path, env={**env, "REOI_LOG_LEVEL": "DEBUG"},
                           capture_output=True, text=True, timeout=120)
    assert debug.returncode == 1 and "Traceback" in debug.stderr, debug.stderr[-500:]


def test_a_port_in_use_is_one_line():
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        line = _one_error_line(CliRunner().invoke(app, ["serve", "segmentation", "--port", str(port)]))
    assert f"port {port}" in line and "already in use" in line


def test_explain_names_what_to_do():
    import httpx

    from reoi.stack import StackError
    from shared.checkpoints import CheckpointMismatch

    request = httpx.Request("POST", "http://127.0.0.1:9/v1/select")
    assert explain(httpx.ConnectError("refused", request=request)).startswith("nothing is listening at http://127.0.0.1:9")
    assert "does not fit" in explain(CheckpointMismatch("x does not fit the world model: size mismatch"))
    assert explain(StackError("depth exited with code 1; log d.log:\nline\nValueError: bad")) == (
        "depth exited with code 1; log d.log; its log ends: ValueError: bad")
    assert explain(CliError("port 1 is already in use: choose another")) == "port 1 is already in use: choose another"
    assert "\n" not in explain(RuntimeError("two\nlines")) and "--debug" in explain(RuntimeError("two\nlines"))


@pytest.mark.skipif(not (REPO_ROOT / "checkpoints" / "depth" / "config.json").is_file(), reason="no shipped depth checkpoint")
def test_a_checkpoint_that_does_not_fit_is_one_line(tmp_path):
    result = CliRunner().invoke(app, ["train", "trust-region", "--checkpoint", str(REPO_ROOT / "checkpoints" / "depth"),
                                      "--data", str(tmp_path), "--out", str(tmp_path / "out"), "--no-progress"])
    line = _one_error_line(result)
    assert "does not fit the world model" in line and "reoi train" in line
    assert not (tmp_path / "out").exists()


def test_the_depth_loader_names_a_world_model_folder():
    from services.depth.model.checkpoint import load_checkpoint
    from shared.checkpoints import CheckpointMismatch

    with pytest.raises(CheckpointMismatch, match="does not fit the depth network"):
        load_checkpoint(REPO_ROOT / "checkpoints" / "world_model")
