"""The Ray Serve config file (deploy/ray/serve_config.yaml), read without importing Ray.

The file is in Serve's own format (`serve deploy` takes it as is on a real cluster); `reoi ray up`
reads from it each service's deployment options (num_replicas or autoscaling_config, ray_actor_options)
and its runtime_env. `check_against_registry` is what the config test runs: one application per
registry service, its deployment named after it, the builder of reoi/ray_serve.py, the gateway at "/"
and each stage at "/<name>", and the gateway's stage URLs at those routes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

import yaml

from reoi.registry import SERVICES, get_spec
from shared.settings import REPO_ROOT

SERVE_CONFIG = REPO_ROOT / "deploy" / "ray" / "serve_config.yaml"
BUILDER = "reoi.ray_serve:build"
# the deployment options `reoi ray up` takes from the file; Serve's schema knows more
DEPLOYMENT_OPTIONS = ("num_replicas", "autoscaling_config", "ray_actor_options", "max_ongoing_requests",
                      "max_queued_requests", "health_check_period_s", "health_check_timeout_s",
                      "graceful_shutdown_timeout_s")


class RayConfigError(ValueError):
    """The Serve config file does not fit the registry or is not Serve's format."""


def route_prefix(name: str) -> str:
    """Where a service is mounted on the Serve proxy: the gateway at "/", a stage at "/<name>"."""
    return "/" if name == "gateway" else f"/{name}"


@dataclass(frozen=True)
class ServiceDeployment:
    name: str
    route_prefix: str
    options: dict          # keyword arguments of `Deployment.options(...)`
    env_vars: dict[str, str] = field(default_factory=dict)


def load(path: Path = SERVE_CONFIG) -> dict:
    try:
        config = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise RayConfigError(f"cannot read the Serve config {path}: {exc}") from None
    if not isinstance(config, dict) or not isinstance(config.get("applications"), list):
        raise RayConfigError(f"{path}: not a Serve config (no `applications` list)")
    return config


def check_against_registry(config: dict) -> None:
    """Raise RayConfigError naming what does not fit the registry."""
    apps = config["applications"]
    names = [app.get("name") for app in apps]
    if sorted(map(str, names)) != sorted(SERVICES):
        raise RayConfigError(f"applications {names} must be the registry's services {list(SERVICES)}, once each")
    for app in apps:
        name = app["name"]
        problems = []
        if app.get("import_path") != BUILDER:
            problems.append(f"import_path must be {BUILDER}")
        if (app.get("args") or {}).get("service") != name:
            problems.append(f"args.service must be {name}")
        if app.get("route_prefix") != route_prefix(name):
            problems.append(f"route_prefix must be {route_prefix(name)}")
        deployments = app.get("deployments") or []
        if [d.get("name") for d in deployments] != [name]:
            problems.append(f"needs exactly one deployment, named {name}")
        for deployment in deployments:
            if "num_replicas" in deployment and "autoscaling_config" in deployment:
                problems.append("num_replicas and autoscaling_config exclude each other")
            if not isinstance(deployment.get("ray_actor_options"), dict):
                problems.append("needs ray_actor_options (num_cpus, num_gpus)")
        env = (app.get("runtime_env") or {}).get("env_vars") or {}
        if name == "gateway":
            port = (config.get("http_options") or {}).get("port", 8000)
            for stage in SERVICES:
                if stage == "gateway":
                    continue
                url = env.get(get_spec(stage).url_env)
                if url is None or urlparse(url).path != route_prefix(stage) or urlparse(url).port != port:
                    problems.append(f"{get_spec(stage).url_env} must be the proxy's {route_prefix(stage)} "
                                    f"on port {port}, got {url!r}")
        if problems:
            raise RayConfigError(f"application {name}: " + "; ".join(problems))


def deployments(path: Path = SERVE_CONFIG) -> dict[str, ServiceDeployment]:
    """Each service's deployment options and env_vars from the file, checked against the registry."""
    config = load(path)
    check_against_registry(config)
    out = {}
    for app in config["applications"]:
        (deployment,) = app["deployments"]
        options = {key: deployment[key] for key in DEPLOYMENT_OPTIONS if key in deployment}
        env = {str(k): str(v) for k, v in ((app.get("runtime_env") or {}).get("env_vars") or {}).items()}
        out[app["name"]] = ServiceDeployment(app["name"], app["route_prefix"], options, env)
    return {name: out[name] for name in SERVICES}
