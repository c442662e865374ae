"""The six services on a local multi-node Ray cluster, as Serve deployments: `reoi ray up` and the Ray tests.

    with RayStack(nodes=2) as stack:           # like reoi.stack.Stack
        httpx.post(stack.urls["gateway"] + "/v1/select", json=body, headers=stack.robot_headers)

`start()` starts a `ray.cluster_utils.Cluster` of `nodes` nodes on this machine, connects a driver,
starts Serve with one proxy (on the head node, at 127.0.0.1:<port>, the gateway's usual port by
default), deploys every service from deploy/ray/serve_config.yaml's options (reoi/ray_serve.py) -- the
gateway at "/", each stage at "/<stage>" -- and waits until the gateway's /readyz is 200 (every stage
ready). The gateway reaches the stages through that proxy with its HttpStages (REOI_<STAGE>_URL =
http://127.0.0.1:<port>/<stage>): Serve routes each call to a replica on whichever node.

Every Ray process binds to 127.0.0.1 (`node_ip_address` of every node, `_node_ip_address` of the
driver); Ray's dashboard and usage stats are off. `stop()` shuts Serve, the driver and every node down.
Credentials as Stack's: ephemeral by default (a robot key and service token of this stack's own, in a
private temp folder), or the settings' files (`credentials="settings"`, `reoi ray up`).
"""

from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import httpx

from reoi.ray_config import SERVE_CONFIG, deployments
from reoi.registry import get_spec
from reoi.stack import StackCredentials, StackError, configured_port, port_in_use
from shared.settings import REPO_ROOT, Settings

LOCALHOST = "127.0.0.1"
CLUSTER_FILE = REPO_ROOT / "out" / "ray" / "cluster.json"  # where `reoi ray status` finds a running `reoi ray up`
READY_POLL_S = 0.5
# No usage stats. And "this node's IP" is loopback: Ray on Linux otherwise resolves 127.0.0.1 in a driver's
# address (and any node address it infers) to the machine's other interface, where nothing listens
# (`ray._private.services.get_node_ip_address`); this switch only changes that answer and `ray start`.
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
REPLICA_PREFIX = "SERVE_REPLICA::"


def replica_deployment(actor_name: str) -> str | None:
    """Serve replica actor name 'SERVE_REPLICA::<app>#<deployment>#<id>' -> its deployment."""
    if not actor_name.startswith(REPLICA_PREFIX):
        return None
    parts = actor_name[len(REPLICA_PREFIX):].split("#")
    return parts[1] if len(parts) >= 2 else None


def live_replicas(actors: dict[str, dict]) -> dict[str, list[tuple[str, dict]]]:
    """Ray's actor table (ray._private.state.actors()) -> per deployment its live Serve replicas, (actor id, entry)
    in actor-name order."""
    out: dict[str, list[tuple[str, dict]]] = {}
    for actor_id, actor in sorted(actors.items(), key=lambda item: item[1].get("Name") or ""):
        name = replica_deployment(actor.get("Name") or "")
        if name is not None and actor.get("State") == "ALIVE":
            out.setdefault(name, []).append((actor_id, actor))
    return out


def cluster_status() -> dict:
    """Of the cluster this driver is connected to: `nodes` (id, alive, address, CPU/GPU) and per deployment
    Serve's status, its replica counts by state and each live replica's actor id and node id."""
    import ray
    from ray import serve
    from ray._private import state

    nodes = [{"node_id": n["NodeID"], "alive": bool(n["Alive"]), "address": n["NodeManagerAddress"],
              "cpus": n.get("Resources", {}).get("CPU", 0), "gpus": n.get("Resources", {}).get("GPU", 0)}
             for n in ray.nodes()]
    replicas = {name: [{"actor_id": actor_id, "actor_name": actor["Name"], "node_id": actor["Address"]["NodeID"]}
                       for actor_id, actor in live]
                for name, live in live_replicas(state.actors()).items()}
    apps = {}
    for app_name, app in serve.status().applications.items():
        for dep_name, dep in app.deployments.items():
            apps[dep_name] = {"application": app_name, "status": str(dep.status.value if hasattr(dep.status, "value") else dep.status),
                              "replica_states": {str(getattr(k, "value", k)): v for k, v in dep.replica_states.items()},
                              "replicas": sorted(replicas.get(dep_name, []), key=lambda r: r["actor_id"])}
    return {"nodes": nodes, "deployments": apps}


def connect(address: str) -> None:
    """Connect this process as a driver of the cluster at `address`, on 127.0.0.1."""
    import ray
    from ray._private import ray_constants

    os.environ.update(RAY_ENV)
    ray_constants.ENABLE_RAY_CLUSTER = False  # read at call time; the env var covers processes importing Ray later
    ray.init(address=address, _node_ip_address=LOCALHOST, log_to_driver=False, logging_level="warning",
             ignore_reinit_error=True)


@dataclass
class RayStack(StackCredentials):
    nodes: int = 2
    port: int | None = None                 # the Serve proxy's port: the gateway's (default: its configured port)
    cpus_per_node: float = 3.0              # logical CPUs of each node (ray_actor_options num_cpus draw on them)
    config: Path = SERVE_CONFIG
    env: dict[str, str] = field(default_factory=dict)  # env_vars of every service (REOI_RECORD_DIR, ...)
    ready_timeout_s: float = 300.0
    settings: Settings | None = None
    credentials: Literal["ephemeral", "settings"] = "ephemeral"
    object_store_mb: int = 150

    def __post_init__(self) -> None:
        if self.nodes < 1:
            raise StackError(f"nodes must be at least 1, got {self.nodes}")
        self._settings = self.settings or Settings()
        self.port = self.port or configured_port(self._settings, "gateway")
        self.deployments = deployments(self.config)
        self._init_credentials()
        self._cluster = None
        self._saved_env: dict[str, str | None] = {}
        self._stopped = threading.Event()

    # -- what callers use (the same names as reoi.stack.Stack) ------------------------------------
    @property
    def base_url(self) -> str:
        return f"http://{LOCALHOST}:{self.port}"

    @property
    def urls(self) -> dict[str, str]:
        return {name: self.base_url + ("" if name == "gateway" else dep.route_prefix)
                for name, dep in self.deployments.items()}

    @property
    def address(self) -> str | None:
        return None if self._cluster is None else self._cluster.address

    # -- start / stop -------------------------------------------------------------------------------
    def service_env(self, name: str) -> dict[str, str]:
        """The env_vars of service `name`'s replicas: the config file's, then this stack's stage URLs,
        credentials and `env`."""
        keys, token = self.credential_files
        env = {**self.deployments[name].env_vars, "REOI_SERVICE_TOKEN_FILE": str(token), **RAY_ENV}
        if name == "gateway":
            env["REOI_API_KEYS_FILE"] = str(keys)
            env.update({get_spec(stage).url_env: url for stage, url in self.urls.items() if stage != "gateway"})
        return {**env, **self.env}

    def _set_env(self, updates: dict[str, str]) -> None:
        for key, value in updates.items():
            self._saved_env.setdefault(key, os.environ.get(key))
            os.environ[key] = value

    def start(self) -> "RayStack":
        import ray
        from ray import serve
        from ray.cluster_utils import Cluster

        from reoi.ray_serve import deployment

        if port_in_use(LOCALHOST, self.port):
            raise StackError(f"port {self.port} is already in use: stop what holds it (`reoi up`?) or choose "
                             f"another with --port")
        self._write_credentials()
        # the nodes (and so every replica) import this checkout's code, and report nothing anywhere
        path = os.environ.get("PYTHONPATH")
        self._set_env({**RAY_ENV, "PYTHONPATH": str(REPO_ROOT) + (os.pathsep + path if path else "")})
        node_args = {"node_ip_address": LOCALHOST, "num_cpus": self.cpus_per_node, "num_gpus": 0,
                     "object_store_memory": self.object_store_mb * 2**20}
        try:
            self._cluster = Cluster(initialize_head=True, head_node_args={**node_args, "include_dashboard": False})
            for _ in range(self.nodes - 1):
                self._cluster.add_node(**node_args)
            connect(self._cluster.address)
            serve.start(proxy_location="HeadOnly", http_options={"host": LOCALHOST, "port": self.port})
            targets = []
            for name, dep in self.deployments.items():
                actor_options = {**dep.options.get("ray_actor_options", {}),
                                 "runtime_env": {"env_vars": self.service_env(name)}}
                made = deployment(name, **{**dep.options, "ray_actor_options": actor_options})
                targets.append(serve.RunTarget(made.bind(), name=name, route_prefix=dep.route_prefix))
            serve.run_many(targets, wait_for_applications_running=True)
        except BaseException:
            self.stop()
            raise
        return self

    def wait_ready(self, timeout_s: float | None = None) -> None:
        """Until the gateway's /readyz answers 200 through the proxy (then every stage is ready)."""
        deadline = time.monotonic() + (self.ready_timeout_s if timeout_s is None else timeout_s)
        last = "no answer"
        with httpx.Client(timeout=5.0, trust_env=False) as client:
            while True:
                try:
                    answer = client.get(self.urls["gateway"] + "/readyz")
                    if answer.status_code == 200:
                        return
                    last = answer.text[:500]
                except httpx.HTTPError as exc:
                    last = repr(exc)
                if time.monotonic() > deadline:
                    raise StackError(f"the Ray stack was not ready after the timeout; the gateway's /readyz: {last}")
                self._stopped.wait(READY_POLL_S)

    def status(self) -> dict:
        return {"address": self.address, "gateway_url": self.urls["gateway"], **cluster_status()}

    def kill_replica(self, name: str) -> str:
        """Kill one live replica of service `name` (no restart by Ray: Serve must replace it); -> its actor id."""
        import ray

        replicas = cluster_status()["deployments"][name]["replicas"]
        if not replicas:
            raise StackError(f"{name} has no live replica to kill")
        victim = replicas[0]
        ray.kill(ray.get_actor(victim["actor_name"], namespace="serve"), no_restart=True)
        return victim["actor_id"]

    def write_cluster_file(self, path: Path = CLUSTER_FILE) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"address": self.address, "gateway_url": self.urls["gateway"], "pid": os.getpid()}))
        return path

    def stop(self) -> None:
        """Serve, the driver, every node, the ephemeral credentials; the environment as it was."""
        import ray

        self._stopped.set()
        try:
            if ray.is_initialized():
                from ray import serve

                try:
                    serve.shutdown()
                except Exception:  # noqa: BLE001 - the cluster goes down next anyway
                    pass
                ray.shutdown()
        finally:
            if self._cluster is not None:
                self._cluster.shutdown()
                self._cluster = None
            self._remove_credentials()
            for key, value in self._saved_env.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
            self._saved_env = {}



def start_ray_stack(nodes: int = 2, env: dict[str, str] | None = None, port: int | None = None,
                    ready_timeout_s: float = 300.0) -> RayStack:
    """One call for `reoi bench-latency --engine ray`: a started, ready RayStack (on a free port by default,
    credentials of its own): `.urls["gateway"]`, `.robot_headers`; `.stop()` when done."""
    from reoi.stack import free_port

    return RayStack(nodes=nodes, env=dict(env or {}), port=port or free_port(), ready_timeout_s=ready_timeout_s).__enter__()
