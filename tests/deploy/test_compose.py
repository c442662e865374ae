"""compose.yaml and docker/Dockerfile agree with the service registry (no Docker engine runs here)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from reoi.registry import SERVICES
from shared.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "compose.yaml").read_text())["services"]
TORCH_SERVICES = {"world_model", "depth"}


def compose_name(name: str) -> str:
    return name.replace("_", "-")


def test_compose_runs_exactly_the_registered_services():
    assert set(COMPOSE) == {compose_name(n) for n in SERVICES}


@pytest.mark.parametrize("name", list(SERVICES))
def test_service_command_port_and_healthcheck(name):
    spec, svc = SERVICES[name], COMPOSE[compose_name(name)]
    assert svc["command"] == ["reoi", "serve", name]
    assert svc["environment"]["REOI_PORT"] == str(spec.default_port)
    probe = " ".join(svc["healthcheck"]["test"])
    assert f"127.0.0.1:{spec.default_port}/readyz" in probe
    exposed = svc.get("expose", []) + [p.split(":")[-1] for p in svc.get("ports", [])]
    assert str(spec.default_port) in exposed
    target = svc["build"]["target"]
    assert target == ("torch" if name in TORCH_SERVICES else "light"), "torch only where the backend needs it"


def test_gateway_reaches_every_stage_by_registry_env_and_waits_for_health():
    gateway = COMPOSE["gateway"]
    env = gateway["environment"]
    for name, spec in SERVICES.items():
        if name == "gateway":
            continue
        assert env[spec.url_env] == f"http://{compose_name(name)}:{spec.default_port}"
        assert gateway["depends_on"][compose_name(name)] == {"condition": "service_healthy"}
        # the env var is one Settings reads
        assert spec.url_env.removeprefix("REOI_").lower() in Settings.model_fields


def test_world_model_is_replicated():
    assert COMPOSE["world-model"]["deploy"]["replicas"] >= 2
    assert "ports" not in COMPOSE["world-model"], "replicas cannot share a host port"


def test_backend_env_names_are_settings():
    for svc in COMPOSE.values():
        for key in svc.get("environment", {}):
            assert key.removeprefix("REOI_").lower() in Settings.model_fields, key


def test_dockerfile_has_both_targets_and_pins_torch():
    text = (ROOT / "docker" / "Dockerfile").read_text()
    assert re.search(r"^FROM .* AS light$", text, re.M) and re.search(r"^FROM .* AS torch$", text, re.M)
    installs = [line for line in text.splitlines() if "pip install" in line and "torch" in line.split("pip install")[1]]
    assert installs, "the torch target installs torch"
    for line in installs:
        assert "torch==2.13.0" in line


def test_credentials_come_from_docker_secrets_and_only_the_gateway_holds_robot_keys():
    secrets = yaml.safe_load((ROOT / "compose.yaml").read_text())["secrets"]
    defaults = {name: Settings.model_fields[f"{name}_file"].default for name in ("api_keys", "service_token")}
    assert {name: ROOT / s["file"] for name, s in secrets.items()} == defaults, "where `reoi keys init` writes them"
    for name in SERVICES:
        svc = COMPOSE[compose_name(name)]
        assert svc["environment"]["REOI_SERVICE_TOKEN_FILE"] == "/run/secrets/service_token"
        robot = name == "gateway"
        assert set(svc["secrets"]) == ({"api_keys", "service_token"} if robot else {"service_token"})
        assert ("REOI_API_KEYS_FILE" in svc["environment"]) is robot
