"""`reoi ray up` as a user runs it: a two-node cluster serving the gateway at --port until SIGTERM, found by
`reoi ray status --json` through its cluster file, and no Ray process left once it has stopped.
Skipped without the `ray` extra."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

pytest.importorskip("ray.serve", reason="the `ray` extra is not installed (pip install '.[ray]')")

from reoi.demo import make_scene  # noqa: E402
from reoi.stack import free_port  # noqa: E402
from shared.settings import REPO_ROOT  # noqa: E402
from tests.auth_fixtures import ROBOT_HEADERS  # noqa: E402
from tests.ray.procs import descendants, running  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc").is_dir(), reason="follows the processes in Linux's /proc")]


def _reoi(*args: str, env: dict, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "reoi.cli", *args], capture_output=True, text=True, env=env,
                          cwd=REPO_ROOT, timeout=timeout)


def test_ray_up_serves_until_sigterm_and_leaves_no_ray_process(tmp_path):
    port, cluster_file = free_port(), tmp_path / "cluster.json"
    # the settings' credentials: the test session's files (tests/auth_fixtures.py), so ROBOT_HEADERS work
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT), "REOI_RECORD_DIR": str(tmp_path / "decisions"),
           "REOI_STAGE_TIMEOUT_S": "60"}
    log_path = tmp_path / "up.log"
    with log_path.open("wb") as log:
        up = subprocess.Popen([sys.executable, "-m", "reoi.cli", "ray", "up", "--nodes", "2", "--port", str(port),
                               "--cluster-file", str(cluster_file)], stdout=log, stderr=subprocess.STDOUT, env=env,
                              cwd=REPO_ROOT, stdin=subprocess.DEVNULL, start_new_session=True)
    tree: set[int] = set()
    try:
        deadline, ready = time.monotonic() + 300, False
        while not ready:
            assert up.poll() is None, log_path.read_text()[-3000:]
            assert time.monotonic() < deadline, log_path.read_text()[-3000:]
            try:
                ready = httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=5, trust_env=False).status_code == 200
            except httpx.HTTPError:
                pass
            threading.Event().wait(0.5)
        tree = descendants(up.pid)
        assert len(tree) > 5  # GCS, raylets, workers, replicas
        status = _reoi("ray", "status", "--json", "--cluster-file", str(cluster_file), env=env)
        assert status.returncode == 0, status.stderr[-2000:]
        printed = json.loads(status.stdout)
        assert len([node for node in printed["nodes"] if node["alive"]]) == 2
        assert printed["gateway_url"] == f"http://127.0.0.1:{port}"
        answer = httpx.post(f"http://127.0.0.1:{port}/v1/select", json=make_scene().select_body(), headers=ROBOT_HEADERS,
                            timeout=120, trust_env=False)
        assert answer.status_code == 200 and answer.json()["decision"] == "execute", answer.text[:500]
    finally:
        up.send_signal(signal.SIGTERM)
        try:
            up.wait(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(up.pid, signal.SIGKILL)
            up.wait()
            pytest.fail("reoi ray up did not stop within 120 s of SIGTERM")
    assert up.returncode == 0, log_path.read_text()[-3000:]
    assert not cluster_file.exists()
    left = [pid for pid in tree if running(pid)]
    assert not left, f"Ray processes still running after `reoi ray up` stopped: {left}"
