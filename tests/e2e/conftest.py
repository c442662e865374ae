"""One real stack for the end-to-end tests: six uvicorn processes on free loopback ports."""

from __future__ import annotations

import pytest

from reoi.registry import SERVICES
from reoi.stack import Stack, free_port


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e")
    with Stack(SERVICES, ports={name: free_port() for name in SERVICES}, log_dir=out / "logs",
               env={"REOI_RECORD_DIR": str(out / "decisions"), "REOI_STAGE_TIMEOUT_S": "60"},
               ready_timeout_s=300) as running:   # waits on every /readyz
        running.out_dir = out
        yield running
