"""The service registry, `reoi serve` argument checks and `Stack` running real processes on loopback."""

from __future__ import annotations

import dataclasses
import os
import signal
import time

import httpx
import pytest
from typer.testing import CliRunner

from reoi.registry import SERVICES, get_spec, parse_names
from reoi.stack import DEFAULT_LOG_DIR, Stack, StackError, free_port
from shared.constants import DEFAULT_PORTS, IMAGE_SIZE
from shared.contracts import SegmentResponse

from tests.polling import wait_for
from tests.services.conftest import frames, tensor_json


def test_registry_covers_every_service_once():
    assert list(SERVICES) == list(DEFAULT_PORTS)
    for name, spec in SERVICES.items():
        assert spec.default_port == DEFAULT_PORTS[name]
        assert spec.url_env == f"REOI_{name.upper()}_URL"
        assert spec.factory.endswith(":create_app")
    assert get_spec("world-model").name == "world_model"
    assert parse_names("verifier, segmentation") == ["segmentation", "verifier"]
    assert parse_names(None) == list(SERVICES)
    with pytest.raises(ValueError, match="known: gateway"):
        get_spec("nope")


def test_serve_rejects_an_unknown_name():
    from reoi.cli import app

    result = CliRunner().invoke(app, ["serve", "nope"])
    assert result.exit_code != 0 and "unknown service" in result.output


def test_stack_children_get_every_url():
    stack = Stack(["segmentation", "inpainting"], ports={"segmentation": 9902, "inpainting": 9903})
    env = stack.child_env()
    assert env["REOI_SEGMENTATION_URL"] == "http://127.0.0.1:9902" and env["REOI_INPAINTING_URL"] == "http://127.0.0.1:9903"


@pytest.mark.e2e
def test_stack_runs_two_services_and_stops_them(tmp_path):
    ports = {"segmentation": free_port(), "inpainting": free_port()}
    with Stack(["segmentation", "inpainting"], ports=ports, log_dir=tmp_path, ready_timeout_s=60) as stack:
        with httpx.Client(trust_env=False, timeout=10, headers=stack.service_headers) as client:
            assert client.get(stack.urls["inpainting"] + "/readyz").json()["ready"] is True
            response = client.post(stack.urls["segmentation"] + "/v1/segment", json={"images": tensor_json(frames(2))})
        assert response.status_code == 200, response.text
        assert SegmentResponse.model_validate(response.json()).id_maps.to_numpy().shape == (2, IMAGE_SIZE, IMAGE_SIZE)
        processes = [svc.process for svc in stack.services.values()]
    assert all(p.poll() is not None for p in processes)
    assert (tmp_path / "segmentation.log").exists()


@pytest.mark.e2e
def test_stack_reports_a_process_that_exits(tmp_path):
    stack = Stack(["inpainting"], ports={"inpainting": free_port()}, log_dir=tmp_path, ready_timeout_s=60)
    service = stack.services["inpainting"]
    service.spec = dataclasses.replace(service.spec, factory="services.no_such_module:create_app")
    with pytest.raises(StackError, match="exited"):
        with stack:
            pass
    assert all(svc.process.poll() is not None for svc in stack.services.values())


class _Exited:
    returncode, pid = -9, 0

    def poll(self):
        return self.returncode


def test_supervisor_backs_off_exponentially_and_keeps_the_rest(tmp_path, monkeypatch):
    stack = Stack(["segmentation", "inpainting"], ports={"segmentation": 9902, "inpainting": 9903}, log_dir=tmp_path,
                  restart_backoff_s=1.0, max_backoff_s=4.0, stable_s=1e9)
    running = type("Running", (), {"poll": lambda self: None, "pid": 1})()
    spawned = []
    monkeypatch.setattr(stack, "_spawn", lambda svc, env, mode="wb": (spawned.append(svc.spec.name),
                                                                     setattr(svc, "process", _Exited())))
    stack.services["segmentation"].process = running
    svc = stack.services["inpainting"]
    now = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: now[0])
    delays = []
    svc.process = _Exited()
    for _ in range(4):
        stack.supervise()                 # notes the exit, schedules the restart
        delays.append(svc.restart_at - now[0])
        now[0] = svc.restart_at
        stack.supervise()                 # restarts it (and the stub exits again at once)
    assert delays == [1.0, 2.0, 4.0, 4.0] and spawned == ["inpainting"] * 4 and svc.restarts == 4
    assert stack.services["segmentation"].process is running
    assert "exited with code -9" in (tmp_path / "inpainting.log").read_text()
    stack.services["segmentation"].process = None   # the stub has nothing to stop
    stack.stop()
    now[0] += 100
    stack.supervise()
    assert spawned == ["inpainting"] * 4, "nothing restarts after stop()"


def test_each_stack_logs_to_a_folder_of_its_own():
    a = Stack(["verifier"]).log_dir
    assert a.parent == DEFAULT_LOG_DIR and str(os.getpid()) in a.name


@pytest.mark.e2e
def test_a_service_killed_with_sigkill_is_restarted_and_the_rest_keep_running(tmp_path):
    ports = {"segmentation": free_port(), "inpainting": free_port()}
    with Stack(["segmentation", "inpainting"], ports=ports, log_dir=tmp_path, ready_timeout_s=60,
               restart_backoff_s=0.2) as stack:
        stack.start_supervisor()
        segmentation, inpainting = stack.services["segmentation"], stack.services["inpainting"]
        seg_pid, old_pid = segmentation.process.pid, inpainting.process.pid
        os.kill(old_pid, signal.SIGKILL)
        wait_for(lambda: inpainting.restarts == 1, 30, "the restart")
        with httpx.Client(trust_env=False, timeout=5, headers=stack.service_headers) as client:
            def ready() -> bool:
                try:
                    return client.get(stack.urls["inpainting"] + "/readyz").status_code == 200
                except httpx.HTTPError:
                    return False

            wait_for(ready, 60, "the restarted inpainting's /readyz")
            assert client.post(stack.urls["segmentation"] + "/v1/segment",
                               json={"images": tensor_json(frames(1))}).status_code == 200
        assert inpainting.process.pid != old_pid and segmentation.process.pid == seg_pid
        assert segmentation.process.poll() is None and segmentation.restarts == 0
        log = (tmp_path / "inpainting.log").read_text()
        assert "exited with code -9" in log and "restarted" in log
