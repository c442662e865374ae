"""`reoi ray up` and `reoi ray status`: the six services as Ray Serve deployments on a local multi-node
cluster (reoi/ray_stack.py). Needs the `ray` extra: `pip install '.[ray]'`."""

from __future__ import annotations

import json
import signal
import socket
import threading
from pathlib import Path
from typing import Annotated, Optional

import typer

from reoi.errors import CliError

ray_app = typer.Typer(no_args_is_help=True)
INSTALL_HINT = "Ray Serve is not installed: pip install '.[ray]' (the `ray` extra, ray[serve]==2.60.*)"


def _require_ray() -> None:
    try:
        import ray  # noqa: F401
        from ray import serve  # noqa: F401
    except ImportError:
        raise CliError(INSTALL_HINT) from None


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _print_status(status: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    nodes = Table(title=f"ray nodes ({status.get('address')})")
    for column in ("node id", "alive", "address", "cpus", "gpus"):
        nodes.add_column(column)
    for node in status["nodes"]:
        nodes.add_row(node["node_id"][:12], str(node["alive"]), node["address"], str(node["cpus"]), str(node["gpus"]))
    console.print(nodes)
    deployments = Table(title=f"serve deployments (gateway {status.get('gateway_url')})")
    for column in ("deployment", "status", "replicas", "on nodes"):
        deployments.add_column(column)
    for name, dep in status["deployments"].items():
        deployments.add_row(name, dep["status"], json.dumps(dep["replica_states"]),
                            ", ".join(r["node_id"][:12] for r in dep["replicas"]))
    console.print(deployments)


@ray_app.command("up")
def ray_up(
    nodes: Annotated[int, typer.Option(min=1, help="nodes of the local cluster (each a raylet on 127.0.0.1)")] = 2,
    port: Annotated[Optional[int], typer.Option(
        help="the Serve proxy's port, where the gateway answers (default: the port of REOI_GATEWAY_URL, 8000)")] = None,
    config: Annotated[Optional[Path], typer.Option(
        help="Serve config with each service's replicas / autoscaling / ray_actor_options "
             "(default: deploy/ray/serve_config.yaml)")] = None,
    cpus_per_node: Annotated[float, typer.Option(min=0.5, help="logical CPUs each node offers the replicas")] = 3.0,
    timeout: Annotated[float, typer.Option(help="seconds to wait until every service is ready")] = 300.0,
    cluster_file: Annotated[Optional[Path], typer.Option(
        help="where to note the cluster's address for `reoi ray status` (default: out/ray/cluster.json)")] = None,
) -> None:
    """Start a local Ray cluster of NODES nodes, deploy every service on Serve, serve the gateway until Ctrl-C.

    Every Ray process binds to 127.0.0.1; Ray's dashboard and usage stats are off. Credentials are the
    settings' files, created if missing (`reoi keys init`); robots need a key: `reoi keys add NAME`.
    `reoi ray status` (another terminal) shows the nodes and where each replica runs."""
    _require_ray()
    from rich.console import Console

    from reoi.ray_config import SERVE_CONFIG, RayConfigError
    from reoi.ray_stack import CLUSTER_FILE, RayStack
    from reoi.stack import StackError

    console = Console()
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` shuts the cluster down too, like Ctrl-C
    try:
        stack = RayStack(nodes=nodes, port=port, config=config or SERVE_CONFIG, cpus_per_node=cpus_per_node,
                         ready_timeout_s=timeout, credentials="settings")
    except RayConfigError as exc:
        raise CliError(str(exc)) from None
    wrote: Path | None = None
    try:
        console.print(f"starting a {nodes}-node Ray cluster on 127.0.0.1 and deploying the services ...")
        stack.start()
        signal.signal(signal.SIGTERM, _interrupt)  # again: ray.init installed a handler of its own
        wrote = stack.write_cluster_file(cluster_file or CLUSTER_FILE)
        stack.wait_ready()
        _print_status(stack.status())
        console.print(f"gateway: {stack.urls['gateway']} (robot keys: {stack.credential_files[0]}); "
                      f"`reoi ray status` shows the cluster. Ctrl-C stops it.")
        threading.Event().wait()
    except KeyboardInterrupt:
        console.print("stopping...")
    except StackError as exc:
        raise CliError(str(exc)) from None
    finally:
        stack.stop()
        if wrote is not None:  # never another `reoi ray up`'s (one that failed on a port in use wrote none)
            wrote.unlink(missing_ok=True)


@ray_app.command("status")
def ray_status(
    as_json: Annotated[bool, typer.Option("--json", help="print JSON: `nodes` and `deployments` (replicas, node ids)")] = False,
    address: Annotated[Optional[str], typer.Option(
        help="the cluster's GCS address (default: the running `reoi ray up`'s, from its cluster file)")] = None,
    cluster_file: Annotated[Optional[Path], typer.Option(
        help="the cluster file `reoi ray up` wrote (default: out/ray/cluster.json)")] = None,
) -> None:
    """The running cluster's nodes and each deployment's replicas with the node each runs on."""
    _require_ray()
    import ray

    from reoi.ray_stack import CLUSTER_FILE, cluster_status, connect

    gateway_url = None
    cluster_file = cluster_file or CLUSTER_FILE
    if address is None:
        if not cluster_file.exists():
            raise CliError(f"no `reoi ray up` is running ({cluster_file} is missing): start one, or pass --address")
        found = json.loads(cluster_file.read_text())
        address, gateway_url = found["address"], found.get("gateway_url")
    host, _, gcs_port = address.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(gcs_port)), timeout=2).close()
    except (OSError, ValueError) as exc:  # ray.init would retry for minutes
        raise CliError(f"no Ray cluster answers at {address} ({exc}): is `reoi ray up` running?") from None
    try:
        connect(address)
        status = {"address": address, "gateway_url": gateway_url, **cluster_status()}
    except ConnectionError as exc:
        raise CliError(f"no Ray cluster answers at {address}: {exc}") from None
    finally:
        ray.shutdown()
    if as_json:
        typer.echo(json.dumps(status, indent=1))
    else:
        _print_status(status)
