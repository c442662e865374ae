"""One real stack for the end-to-end tests: six uvicorn processes on free loopback ports."""

from __future__ import annotations

import pytest

from reoi.registry import SERVICES
from reoi.stack import Stack, StackError, free_port


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e")
    running = Stack(SERVICES, ports={name: free_port() for name in SERVICES}, log_dir=out / "logs",
                    env={"REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": "60",
                         "REOI_DEFAULT_DEADLINE_MS": "300000"}, ready_timeout_s=300)
    try:
        running.__enter__()   # starts the six processes and waits on every /readyz
    except StackError as exc:
        if "FileNotFoundError" in str(exc):  # a model checkpoint is not trained on this machine
            pytest.skip(f"a backend has no checkpoint: {exc}")
        raise
    running.out_dir = out
    try:
        yield running
    finally:
        running.stop()
