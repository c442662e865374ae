"""The six services as Ray Serve deployments on a local two-node cluster (reoi.ray_stack.RayStack): one
cluster for the module, shut down at its end. Skipped where the `ray` extra is not installed.

The demo request gets the same decision as from local processes (reoi.stack.Stack); `reoi ray status
--json` lists both nodes and every replica's node; every Ray process listens on loopback only; a stage
route still needs the service token behind Serve's proxy; and with the world model's replica killed
the gateway escalates, never executes, until Serve has replaced it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

pytest.importorskip("ray.serve", reason="the `ray` extra is not installed (pip install '.[ray]')")

from reoi.demo import make_scene  # noqa: E402
from reoi.ray_stack import RayStack, start_ray_stack  # noqa: E402
from reoi.registry import SERVICES  # noqa: E402
from reoi.stack import Stack, free_port  # noqa: E402
from shared.settings import REPO_ROOT  # noqa: E402
from tests.ray.procs import descendants, listening  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.slow]
ENV = {"REOI_STAGE_TIMEOUT_S": "30", "REOI_DEFAULT_DEADLINE_MS": "120000"}
ESCALATING_CODES = {"stage_failed", "stage_unavailable", "deadline"}


@pytest.fixture(scope="module")
def demo_body() -> dict:
    return make_scene().select_body(mode="reoi")


def select(url: str, headers: dict, body: dict) -> dict:
    answer = httpx.post(url + "/v1/select", json=body, headers=headers, timeout=120, trust_env=False)
    assert answer.status_code == 200, answer.text[:500]
    return answer.json()


def verdict(answer: dict) -> dict:
    return {"decision": answer["decision"], "selected": answer["selected"], "reason_code": answer["reason_code"],
            "plans": [p["status"] for p in answer["plans"]],
            "distractors": [d["mask_id"] for d in answer["distractors"]]}


@pytest.fixture(scope="module")
def local_answer(tmp_path_factory, demo_body) -> dict:
    """The demo request's answer from six local processes (started and stopped before the cluster)."""
    out = tmp_path_factory.mktemp("local")
    with Stack(SERVICES, ports={name: free_port() for name in SERVICES}, log_dir=out / "logs",
               env={**ENV, "REOI_RECORD_DIR": str(out / "decisions")}, ready_timeout_s=300) as stack:
        return select(stack.urls["gateway"], stack.robot_headers, demo_body)


@pytest.fixture(scope="module")
def ray_stack(tmp_path_factory):
    out = tmp_path_factory.mktemp("ray")
    stack: RayStack = start_ray_stack(nodes=2, env={**ENV, "REOI_RECORD_DIR": str(out / "decisions")})
    try:
        yield stack
    finally:
        stack.stop()


def test_the_demo_request_gets_the_same_decision_as_local_processes(local_answer, ray_stack, demo_body):
    on_ray = select(ray_stack.urls["gateway"], ray_stack.robot_headers, demo_body)
    assert verdict(on_ray) == verdict(local_answer)
    assert on_ray["decision"] == "execute" and on_ray["distractors"]  # the demo scene exercises every stage


def test_status_lists_both_nodes_and_where_every_replica_runs(ray_stack):
    status = ray_stack.status()
    nodes = {node["node_id"] for node in status["nodes"] if node["alive"]}
    assert len(nodes) == 2 and all(node["address"] == "127.0.0.1" for node in status["nodes"])
    assert list(status["deployments"]) == list(SERVICES)
    placed = set()
    for name, deployment in status["deployments"].items():
        assert deployment["status"] == "HEALTHY", (name, deployment)
        assert deployment["replicas"], name
        placed |= {replica["node_id"] for replica in deployment["replicas"]}
    assert placed == nodes  # replicas on both nodes

    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    out = subprocess.run([sys.executable, "-m", "reoi.cli", "ray", "status", "--json", "--address", ray_stack.address],
                         capture_output=True, text=True, timeout=120, env=env, cwd=REPO_ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    printed = json.loads(out.stdout)
    assert {node["node_id"] for node in printed["nodes"]} == nodes
    assert {name: [r["node_id"] for r in d["replicas"]] for name, d in printed["deployments"].items()} == \
        {name: [r["node_id"] for r in d["replicas"]] for name, d in status["deployments"].items()}


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads Linux's /proc")
def test_every_ray_process_listens_on_loopback_only(ray_stack):
    sockets = listening(descendants(os.getpid()))
    assert len(sockets) > 10  # GCS, raylets, workers, Serve's proxy and replicas
    exposed = [(str(a), pid) for a, pid in sockets
               if not (a.is_loopback or (getattr(a, "ipv4_mapped", None) and a.ipv4_mapped.is_loopback))]
    assert not exposed


def test_a_stage_behind_serve_still_needs_the_service_token(ray_stack):
    url = ray_stack.urls["verifier"] + "/v1/verify"
    assert httpx.post(url, json={}, headers=ray_stack.robot_headers, trust_env=False, timeout=30).status_code == 401
    with_token = httpx.post(url, json={}, headers=ray_stack.service_headers, trust_env=False, timeout=30)
    assert with_token.status_code == 422  # authenticated, then the body is refused naming the fields


def test_a_killed_replica_escalates_until_serve_replaces_it(ray_stack, demo_body):
    def live() -> set[str]:
        return {r["actor_id"] for r in ray_stack.status()["deployments"]["world_model"]["replicas"]}

    url, headers = ray_stack.urls["gateway"], ray_stack.robot_headers
    killed = ray_stack.kill_replica("world_model")  # its only replica: the first stage every request calls
    first = select(url, headers, demo_body)
    assert first["decision"] == "escalate" and first["selected"] is None, verdict(first)
    assert first["reason_code"] in ESCALATING_CODES

    deadline = time.monotonic() + 120
    answers = [first]
    while True:
        answer = select(url, headers, demo_body)
        answers.append(answer)
        replaced = bool(live() - {killed})
        if not replaced:  # no replica up during the whole request: it must not execute
            assert answer["decision"] == "escalate" and answer["reason_code"] in ESCALATING_CODES, verdict(answer)
        elif answer["decision"] == "execute":
            break
        assert time.monotonic() < deadline, [verdict(a) for a in answers]
        threading.Event().wait(0.5)
    assert killed not in live()
    assert ray_stack.status()["deployments"]["world_model"]["status"] == "HEALTHY"
