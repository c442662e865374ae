"""Run the services as local processes: `Stack` starts them, waits for `/readyz`, stops them.

    with Stack(["segmentation", "inpainting"], ports={"segmentation": 9102}) as stack:
        httpx.post(stack.urls["segmentation"] + "/v1/segment", ...)

Each process is `python -m uvicorn --factory <registry factory>` in the repository root; its
stdout/stderr go to `<log_dir>/<name>.log`. Every child gets `REOI_<NAME>_URL` of every service in
the stack, so the gateway calls the ports this stack chose. `reoi up` and the end-to-end tests use it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

import httpx

from reoi.registry import SERVICES, ServiceSpec, get_spec
from shared.settings import REPO_ROOT, Settings

DEFAULT_LOG_DIR = REPO_ROOT / "out" / "logs"
READY_POLL_S = 0.2      # pause between /readyz probes while a stack starts
STOP_GRACE_S = 10.0     # SIGTERM -> SIGKILL after this long


class StackError(RuntimeError):
    """A service exited, failed to load its backend or was not ready in time."""


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on right now (for tests)."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def port_in_use(host: str, port: int) -> bool:
    """Whether something already listens on host:port (binds the way uvicorn does, with SO_REUSEADDR)."""
    with socket.socket() as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError:
            return True
    return False


def configured_port(settings: Settings, name: str) -> int:
    """Where `name` listens by default: the port of settings' `<name>_url`, else the registry default."""
    return urlparse(settings.url_of(name)).port or get_spec(name).default_port


@dataclass
class ServiceProcess:
    spec: ServiceSpec
    host: str
    port: int
    log_path: Path
    process: subprocess.Popen | None = None
    ready: bool = False

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def log_tail(self, lines: int = 20) -> str:
        if not self.log_path.exists():
            return "(no log)"
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])


@dataclass
class Stack:
    names: Iterable[str] | None = None
    ports: dict[str, int] = field(default_factory=dict)
    host: str = "127.0.0.1"
    log_dir: Path = DEFAULT_LOG_DIR
    env: dict[str, str] = field(default_factory=dict)
    ready_timeout_s: float = 120.0
    settings: Settings | None = None

    def __post_init__(self) -> None:
        settings = self.settings or Settings()
        names = [get_spec(n).name for n in (self.names or SERVICES)]
        self.services: dict[str, ServiceProcess] = {
            name: ServiceProcess(
                spec=SERVICES[name], host=self.host, port=self.ports.get(name) or configured_port(settings, name),
                log_path=Path(self.log_dir) / f"{name}.log",
            )
            for name in names
        }
        self._stopped = threading.Event()

    @property
    def urls(self) -> dict[str, str]:
        return {name: svc.url for name, svc in self.services.items()}

    def child_env(self) -> dict[str, str]:
        env = {**os.environ, **self.env}
        env.update({svc.spec.url_env: svc.url for svc in self.services.values()})
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def start(self) -> "Stack":
        Path(self.log_dir).mkdir(parents=True, exist_ok=True)
        env = self.child_env()
        taken = [f"{svc.spec.name} {svc.port}" for svc in self.services.values() if port_in_use(svc.host, svc.port)]
        if taken:
            raise StackError(f"port already in use ({', '.join(taken)}): stop what holds it (another `reoi up`?) or "
                             f"set REOI_<SERVICE>_URL to other ports")
        for svc in self.services.values():
            command = [
                sys.executable, "-m", "uvicorn", "--factory", svc.spec.factory,
                "--host", svc.host, "--port", str(svc.port), "--log-level", "warning",
            ]
            with svc.log_path.open("wb") as log:
                svc.process = subprocess.Popen(
                    command, cwd=REPO_ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL, start_new_session=True,
                )
        return self

    def check_alive(self) -> None:
        """Raise StackError if any started process has exited."""
        for name, svc in self.services.items():
            if svc.process is not None and svc.process.poll() is not None:
                raise StackError(f"{name} exited with code {svc.process.returncode}; log {svc.log_path}:\n{svc.log_tail()}")

    def _probe(self, svc: ServiceProcess, client: httpx.Client) -> bool:
        try:
            response = client.get(f"{svc.url}/readyz")
        except httpx.HTTPError:
            return False
        if response.status_code == 200:
            return True
        error = response.json().get("error") if response.headers.get("content-type", "").startswith("application/json") else None
        if error:
            raise StackError(f"{svc.spec.name} failed to load its backend: {error}")
        return False

    def wait_ready(self, timeout_s: float | None = None, on_ready: Callable[[str], None] | None = None) -> None:
        """Block until every service answers /readyz 200; `on_ready(name)` as each one does."""
        deadline = time.monotonic() + (timeout_s if timeout_s is not None else self.ready_timeout_s)
        with httpx.Client(timeout=2.0, trust_env=False) as client:
            while pending := [s for s in self.services.values() if not s.ready]:
                self.check_alive()
                for svc in pending:
                    if self._probe(svc, client):
                        svc.ready = True
                        if on_ready is not None:
                            on_ready(svc.spec.name)
                if all(s.ready for s in self.services.values()):
                    return
                if time.monotonic() > deadline:
                    names = ", ".join(s.spec.name for s in self.services.values() if not s.ready)
                    raise StackError(f"not ready after the timeout: {names} (logs in {self.log_dir})")
                self._stopped.wait(READY_POLL_S)

    def stop(self, grace_s: float = STOP_GRACE_S) -> None:
        """SIGTERM every process (uvicorn shuts down cleanly), SIGKILL what is left after `grace_s`."""
        self._stopped.set()
        running = [s.process for s in self.services.values() if s.process is not None and s.process.poll() is None]
        for process in running:
            process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for process in running:
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()

    def __enter__(self) -> "Stack":
        self.start()
        try:
            self.wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
