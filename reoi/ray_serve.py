"""Every service as a Ray Serve deployment, built from its own app factory (reoi/registry.py).

A deployment's replica calls the service's `create_app(Settings())` (settings from the replica's
environment: the application's runtime_env env_vars) and Serve mounts that FastAPI app as its ingress
(`serve.ingress`, late-bound: the app is built in the replica, never pickled). Routes, middleware
(request id, deadline, body limit, auth, admission), lifespan (the backend loads in a thread) and
/readyz are the same as under uvicorn. Serve's health check fails a replica whose backend failed to
load, so Serve replaces it.

`build({"service": name})` is the import_path builder of deploy/ray/serve_config.yaml.
Needs the `ray` extra: `pip install '.[ray]'`.
"""

from __future__ import annotations

import importlib

import ray
from ray import serve
from ray.serve import Application

from reoi.registry import ServiceSpec, get_spec


def bind_replica_grpc_to_node_ip() -> None:
    """Ray 2.60's replica binds its inter-deployment gRPC server to every interface ("[::]:0",
    ray/serve/_private/replica.py); bind it to this node's own address instead (127.0.0.1 on
    `reoi ray up`'s nodes, the node's IP on a real cluster, where callers reach it anyway)."""
    from ray.serve._private import replica

    original = replica.add_port_to_grpc_server
    if getattr(original, "reoi_node_ip", False):
        return

    def add_port(server, address: str):
        if address.startswith("[::]:"):
            ip = ray.util.get_node_ip_address()
            address = f"{f'[{ip}]' if ':' in ip else ip}:{address.rsplit(':', 1)[1]}"
        return original(server, address)

    add_port.reoi_node_ip = True
    replica.add_port_to_grpc_server = add_port


class PicklableBodies:
    """Pure ASGI middleware for a replica behind Serve's proxy. Serve pickles every ASGI message a replica sends,
    to carry it to the proxy, and a memoryview does not pickle: the binary tensor bodies stream as views of the
    arrays (shared.wire.chunks), so a stage answered binary failed there (`cannot pickle memoryview objects`, the
    gateway escalating). A body that is a view becomes bytes here: the one copy that pickling makes anyway."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_picklable(message) -> None:
            body = message.get("body")
            if isinstance(body, memoryview):
                message = {**message, "body": body.tobytes()}
            await send(message)

        await self.app(scope, receive, send_picklable)


def build_app(spec: ServiceSpec):
    """The service's FastAPI app, from its registry factory and this process's settings, its answers picklable."""
    from shared.settings import Settings

    module, function = spec.factory.split(":", 1)
    app = getattr(importlib.import_module(module), function)(Settings())
    app.add_middleware(PicklableBodies)  # outermost: it sees what the app's own middleware sends
    return app


def deployment(name: str, **options):
    """The Serve deployment of service `name` (`options`: Deployment.options, e.g. autoscaling_config)."""
    spec = get_spec(name)

    @serve.ingress()
    class Service:
        def __init__(self) -> None:
            self.service = spec.name
            bind_replica_grpc_to_node_ip()  # the replica starts that server after this constructor

        def __serve_build_asgi_app__(self):
            return build_app(spec)

        def check_health(self) -> None:
            """Serve's periodic health check: a backend that failed to load fails it (Serve replaces the
            replica); one still loading passes (its /readyz says 503 meanwhile)."""
            error = getattr(self.app.state, "load_error", None)
            if error:
                raise RuntimeError(f"{self.service} backend failed to load: {error}")

    Service.__name__ = Service.__qualname__ = f"{spec.name}_service"
    made = serve.deployment(name=spec.name)(Service)
    return made.options(**options) if options else made


def build(args: dict) -> Application:
    """Serve config builder (import_path `reoi.ray_serve:build`, args `{service: NAME}`)."""
    name = (args or {}).get("service")
    if not name:
        raise ValueError("args.service is required: one of the registry's services")
    return deployment(name).bind()
