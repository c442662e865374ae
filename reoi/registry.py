"""The one registry of the six processes: name -> app factory, default port, URL env var.

`reoi serve`, `reoi up`, `reoi.stack.Stack`, the compose test and the docs read it from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.constants import DEFAULT_PORTS


@dataclass(frozen=True)
class ServiceSpec:
    name: str
    factory: str       # uvicorn factory "module:function" returning a FastAPI app
    default_port: int
    url_env: str       # environment variable the gateway (and others) read this service's URL from
    summary: str

    @property
    def module(self) -> str:
        return self.factory.split(":", 1)[0]


def _spec(name: str, module: str, summary: str) -> ServiceSpec:
    return ServiceSpec(name, f"{module}:create_app", DEFAULT_PORTS[name], f"REOI_{name.upper()}_URL", summary)


SERVICES: dict[str, ServiceSpec] = {
    spec.name: spec
    for spec in (
        _spec("gateway", "gateway.app", "robot-facing API: /v1/select, /v1/reimagine"),
        _spec("world_model", "services.world_model.app", "rolls out B action plans in one batch"),
        _spec("segmentation", "services.segmentation.app", "instance masks + numbered overlay"),
        _spec("inpainting", "services.inpainting.app", "removes masked distractors"),
        _spec("depth", "services.depth.app", "relative depth per pixel and per instance"),
        _spec("verifier", "services.verifier.app", "distractor flags and plan verdicts"),
    )
}
assert tuple(SERVICES) == tuple(DEFAULT_PORTS), "every service in DEFAULT_PORTS needs a registry entry"


def get_spec(name: str) -> ServiceSpec:
    """The spec of `name` (dashes allowed: world-model); unknown -> ValueError listing the names."""
    key = name.replace("-", "_")
    if key not in SERVICES:
        raise ValueError(f"unknown service {name!r}; known: {', '.join(SERVICES)}")
    return SERVICES[key]


def parse_names(only: str | None) -> list[str]:
    """'a,b' -> the specs' names in registry order; None/'' -> all six."""
    if not only:
        return list(SERVICES)
    wanted = {get_spec(part.strip()).name for part in only.split(",") if part.strip()}
    return [name for name in SERVICES if name in wanted]
