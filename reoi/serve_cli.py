"""`reoi serve NAME` and `reoi up`: run one service, or all six as local processes."""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from typing import Annotated, Optional

import typer

from reoi.registry import SERVICES, get_spec, parse_names


def serve(
    name: Annotated[str, typer.Argument(help=f"one of: {', '.join(SERVICES)}")],
    host: Annotated[Optional[str], typer.Option(help="interface to bind (default: settings.host)")] = None,
    port: Annotated[Optional[int], typer.Option(help="port (default: REOI_PORT, else the port of REOI_<NAME>_URL)")] = None,
) -> None:
    """Run one service with uvicorn."""
    import uvicorn

    from reoi.errors import CliError
    from reoi.stack import configured_port, port_in_use
    from shared.settings import get_settings

    try:
        spec = get_spec(name)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="NAME") from None
    settings = get_settings()
    port = port or settings.port or configured_port(settings, spec.name)
    host = host or settings.host
    if port_in_use(host, port):
        raise CliError(f"port {port} on {host} is already in use: stop what holds it (another `reoi serve` or "
                       f"`reoi up`?) or choose another with --port")
    uvicorn.run(spec.factory, factory=True, host=host, port=port, log_level=settings.log_level)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def up(
    only: Annotated[Optional[str], typer.Option(help="comma-separated subset, e.g. segmentation,inpainting")] = None,
    wait: Annotated[bool, typer.Option("--wait/--no-wait", help="wait for every /readyz before printing the table")] = True,
    timeout: Annotated[float, typer.Option(help="seconds to wait for readiness")] = 180.0,
    log_dir: Annotated[Optional[Path], typer.Option(
        help="this stack's log folder (default: out/logs/<UTC time>-<pid>)")] = None,
) -> None:
    """Start the services as subprocesses, wait until ready, run until Ctrl-C, then stop them.

    A service that crashes is restarted with backoff while the others keep running (the gateway
    escalates meanwhile). Credentials are the settings' files, created if missing (`reoi keys init`);
    robots need a key: `reoi keys add NAME`."""
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from reoi.stack import Stack, StackError, new_log_dir
    from shared.auth import parse_keys

    try:
        names = parse_names(only)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--only") from None
    console = Console()
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops the children too, like Ctrl-C
    stack = Stack(names, ready_timeout_s=timeout, log_dir=log_dir or new_log_dir(), credentials="settings",
                  on_event=lambda name, message: console.print(f"[yellow]{message}")).start()
    try:
        if wait:
            with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(), console=console) as progress:
                tasks = {n: progress.add_task(f"{n} starting", total=1) for n in names}

                def _ready(name: str) -> None:
                    progress.update(tasks[name], completed=1, description=f"[green]{name} ready")

                stack.wait_ready(on_ready=_ready)
        table = Table(title="reoi services" + ("" if wait else " (not waited for)"))
        for column in ("service", "url", "log"):
            table.add_column(column)
        for name, svc in stack.services.items():
            table.add_row(name, svc.url, str(svc.log_path))
        console.print(table)
        keys, _ = stack.credential_files
        if "gateway" in names and not parse_keys(keys.read_text()):
            console.print(f"[yellow]{keys} holds no robot key yet: "
                          "every /v1/* call gets 401 until `reoi keys add NAME`")
        console.print(f"robot keys: {keys}. Ctrl-C stops them.")
        idle = threading.Event()
        while not idle.wait(0.2):
            stack.supervise()
    except KeyboardInterrupt:
        console.print("stopping...")
    except StackError as exc:
        console.print(f"[red]{exc}")
        raise typer.Exit(1) from None
    finally:
        stack.stop()
