"""Run the services as local processes: `Stack` starts them, waits for `/readyz`, stops them.

    with Stack(["segmentation", "inpainting"], ports={"segmentation": 9102}) as stack:
        httpx.post(stack.urls["segmentation"] + "/v1/segment", ...)

Each process is `python -m uvicorn --factory <registry factory>` in the repository root; its
stdout/stderr go to `<log_dir>/<name>.log` (by default a folder of this stack's own under out/logs/).
Every child gets `REOI_<NAME>_URL` of every service in the stack, so the gateway calls the ports this
stack chose. `reoi up` and the end-to-end tests use it.

Credentials: by default (`credentials="ephemeral"`) a stack makes a robot key and a service token of
its own: their files (the key's hash, the token) go to a private temp folder that the children's
REOI_API_KEYS_FILE / REOI_SERVICE_TOKEN_FILE point at, removed on stop; the clear key lives only in
memory (`stack.api_key`, `stack.robot_headers`). `credentials="settings"` (`reoi up`) uses the files of
the settings instead, creating them if missing (`reoi keys init`).

Supervision (`supervise()` in a loop, or `start_supervisor()` in a thread): a service that exits is
restarted with exponential backoff (`restart_backoff_s`, doubled per crash in a row, at most
`max_backoff_s`; a service that stayed up `stable_s` starts again from the first delay); the others
keep running. Its log gets a `[supervisor]` line per exit and restart.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Literal
from urllib.parse import urlparse

import httpx

from reoi.registry import SERVICES, ServiceSpec, get_spec
from shared.auth import init_files, new_secret, read_service_token, sha256_hex
from shared.settings import REPO_ROOT, Settings

DEFAULT_LOG_DIR = REPO_ROOT / "out" / "logs"   # each stack writes to a folder of its own under it
READY_POLL_S = 0.2      # pause between /readyz probes while a stack starts
STOP_GRACE_S = 10.0     # SIGTERM -> SIGKILL after this long
SUPERVISE_POLL_S = 0.2  # how often the supervisor looks for exited services
STACK_KEY_NAME = "stack"  # client name of an ephemeral stack's robot key (in every decision record)


def new_log_dir(root: Path = DEFAULT_LOG_DIR) -> Path:
    """A log folder of this stack's own: <root>/<UTC time>-<pid>."""
    return Path(root) / f"{datetime.now(timezone.utc):%Y%m%d-%H%M%S}-{os.getpid()}"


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
    restarts: int = 0                 # how many times the supervisor restarted it
    crashes_in_a_row: int = 0
    started_at: float = 0.0           # time.monotonic() of the last start
    restart_at: float | None = None   # when the supervisor starts it again (after an exit)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def log_tail(self, lines: int = 20) -> str:
        if not self.log_path.exists():
            return "(no log)"
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])


class StackCredentials:
    """A stack's credentials (Stack and reoi.ray_stack.RayStack): with `credentials="ephemeral"` a robot key
    and a service token of its own, written to a private temp folder (removed on stop); with "settings"
    the settings' files, created if missing. Needs `self.credentials` and `self._settings`. Also the
    context manager both stacks share."""

    credentials: Literal["ephemeral", "settings"]
    _settings: Settings

    def __enter__(self):
        """Start, wait until every service is ready (stopping again if that fails), and stop on exit.
        Needs `start()`, `wait_ready()` and `stop()`."""
        self.start()
        try:
            self.wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _init_credentials(self) -> None:
        self._secrets_dir: Path | None = None
        self.api_key: str | None = new_secret() if self.credentials == "ephemeral" else None
        self._service_token: str | None = new_secret() if self.credentials == "ephemeral" else None

    @property
    def credential_files(self) -> tuple[Path, Path]:
        """(api keys file, service token file) the children use."""
        if self._secrets_dir is not None:
            return self._secrets_dir / "api_keys", self._secrets_dir / "service_token"
        return Path(self._settings.api_keys_file).resolve(), Path(self._settings.service_token_file).resolve()

    @property
    def robot_headers(self) -> dict[str, str]:
        """Authorization for the gateway's /v1/* (ephemeral stacks only: settings' keys are not known in clear)."""
        if self.api_key is None:
            raise StackError("this stack uses the settings' keys: send one of yours (`reoi keys add NAME`)")
        return {"Authorization": f"Bearer {self.api_key}"}

    @property
    def service_token(self) -> str:
        """The token every stage route needs (tests, the benchmark's direct calls)."""
        return self._service_token or read_service_token(self.credential_files[1])

    @property
    def service_headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.service_token}"}

    def _write_credentials(self) -> None:
        if self.credentials == "settings":
            init_files(*self.credential_files)
            return
        self._secrets_dir = Path(tempfile.mkdtemp(prefix="reoi-stack-secrets-"))  # mode 0700
        keys, token = self.credential_files
        for path, text in ((keys, f"{STACK_KEY_NAME}:{sha256_hex(self.api_key)}\n"), (token, self._service_token + "\n")):
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "w") as handle:
                handle.write(text)

    def _remove_credentials(self) -> None:
        if self._secrets_dir is not None:
            shutil.rmtree(self._secrets_dir, ignore_errors=True)
            self._secrets_dir = None


@dataclass
class Stack(StackCredentials):
    names: Iterable[str] | None = None
    ports: dict[str, int] = field(default_factory=dict)
    host: str = "127.0.0.1"
    log_dir: Path = field(default_factory=new_log_dir)
    env: dict[str, str] = field(default_factory=dict)
    ready_timeout_s: float = 120.0
    settings: Settings | None = None
    credentials: Literal["ephemeral", "settings"] = "ephemeral"
    restart_backoff_s: float = 0.5
    max_backoff_s: float = 30.0
    stable_s: float = 30.0
    on_event: Callable[[str, str], None] | None = None  # (service, message) per exit / restart

    def __post_init__(self) -> None:
        settings = self.settings or Settings()
        self._settings = settings
        names = [get_spec(n).name for n in (self.names or SERVICES)]
        self.services: dict[str, ServiceProcess] = {
            name: ServiceProcess(
                spec=SERVICES[name], host=self.host, port=self.ports.get(name) or configured_port(settings, name),
                log_path=Path(self.log_dir) / f"{name}.log",
            )
            for name in names
        }
        self._stopped = threading.Event()
        self._lock = threading.Lock()      # spawning vs stopping
        self._supervisor: threading.Thread | None = None
        self._init_credentials()

    @property
    def urls(self) -> dict[str, str]:
        return {name: svc.url for name, svc in self.services.items()}

    def child_env(self) -> dict[str, str]:
        env = {**os.environ, **self.env}
        env.update({svc.spec.url_env: svc.url for svc in self.services.values()})
        keys, token = self.credential_files
        env.update({"REOI_API_KEYS_FILE": str(keys), "REOI_SERVICE_TOKEN_FILE": str(token)})
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def _spawn(self, svc: ServiceProcess, env: dict[str, str], mode: str = "wb") -> None:
        command = [
            sys.executable, "-m", "uvicorn", "--factory", svc.spec.factory,
            "--host", svc.host, "--port", str(svc.port), "--log-level", "warning",
        ]
        with svc.log_path.open(mode) as log:
            svc.process = subprocess.Popen(
                command, cwd=REPO_ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True,
            )
        svc.started_at = time.monotonic()

    def start(self) -> "Stack":
        Path(self.log_dir).mkdir(parents=True, exist_ok=True)
        self._write_credentials()
        env = self.child_env()
        taken = [f"{svc.spec.name} {svc.port}" for svc in self.services.values() if port_in_use(svc.host, svc.port)]
        if taken:
            raise StackError(f"port already in use ({', '.join(taken)}): stop what holds it (another `reoi up`?) or "
                             f"set REOI_<SERVICE>_URL to other ports")
        for svc in self.services.values():
            self._spawn(svc, env)
        return self

    def _note(self, svc: ServiceProcess, message: str) -> None:
        with svc.log_path.open("a") as log:
            log.write(f"[supervisor {datetime.now(timezone.utc):%H:%M:%S}] {message}\n")
        if self.on_event is not None:
            self.on_event(svc.spec.name, message)

    def supervise(self) -> None:
        """One supervision pass: note services that exited, restart those whose backoff has passed."""
        now = time.monotonic()
        with self._lock:
            if self._stopped.is_set():
                return
            for svc in self.services.values():
                if svc.process is None or svc.process.poll() is None:
                    continue
                if svc.restart_at is None:  # it just exited
                    svc.ready = False
                    svc.crashes_in_a_row = 1 if now - svc.started_at >= self.stable_s else svc.crashes_in_a_row + 1
                    delay = min(self.max_backoff_s, self.restart_backoff_s * 2 ** (svc.crashes_in_a_row - 1))
                    svc.restart_at = now + delay
                    self._note(svc, f"{svc.spec.name} exited with code {svc.process.returncode}; "
                                    f"restarting in {delay:.1f}s (crash {svc.crashes_in_a_row} in a row)")
                elif now >= svc.restart_at:
                    svc.restart_at = None
                    svc.restarts += 1
                    self._spawn(svc, self.child_env(), mode="ab")
                    self._note(svc, f"{svc.spec.name} restarted (pid {svc.process.pid}, restart {svc.restarts})")

    def start_supervisor(self) -> threading.Thread:
        """Supervise in a daemon thread until stop()."""
        def loop() -> None:
            while not self._stopped.wait(SUPERVISE_POLL_S):
                self.supervise()

        self._supervisor = threading.Thread(target=loop, name="reoi-stack-supervisor", daemon=True)
        self._supervisor.start()
        return self._supervisor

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
        with self._lock:   # no restart after this point
            self._stopped.set()
        if self._supervisor is not None and self._supervisor is not threading.current_thread():
            self._supervisor.join(timeout=5)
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
        self._remove_credentials()

