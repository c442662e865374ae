"""The service registry, `reoi serve` argument checks and `Stack` running real processes on loopback."""

from __future__ import annotations

import dataclasses

import httpx
import pytest
from typer.testing import CliRunner

from reoi.registry import SERVICES, get_spec, parse_names
from reoi.stack import Stack, StackError, free_port
from shared.constants import DEFAULT_PORTS, IMAGE_SIZE
from shared.contracts import SegmentResponse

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
