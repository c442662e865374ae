"""Bearer authentication for every process: robot API keys at the gateway, the service token at the stages.

- Robot keys live in `settings.api_keys_file`, one `name:sha256-hex` per line (`#` comments and blank
  lines allowed). Only hashes are stored; a presented key is hashed and compared with every stored
  hash with `hmac.compare_digest` (constant time, and every line is compared, so the time does not
  say which line matched). The file is re-read when it changes (`reoi keys add` needs no restart).
- The service token lives in `settings.service_token_file` (the clear token: the gateway must send
  it). Stages compare the sha256 of the presented token with the sha256 of the file's, in constant time.
- `AuthGuard` (pure ASGI middleware) decides per path: `/healthz` and `/readyz` are always open
  (probes); `/docs`, `/openapi.json`, `/metrics` are open only with `settings.open_ops_endpoints`;
  every other path needs a robot key (gateway) or the service token (stages). Anything else gets
  401 with `WWW-Authenticate: Bearer` in the project's error format. The authenticated client's name
  goes to `request.state.client_name` ("gateway" for the service token, the key's name for a robot).

Clear keys are never logged: failures log only the reason and the path.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import re
import secrets
import threading
from dataclasses import dataclass
from pathlib import Path

from fastapi import Security
from fastapi.security import HTTPBearer
from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from shared.contracts import ErrorDetail, ErrorResponse

log = logging.getLogger("reoi.auth")

OPEN_PATHS = frozenset({"/healthz", "/readyz"})
OPS_PATHS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc", "/openapi.json", "/metrics"})
SERVICE_CLIENT = "gateway"  # request.state.client_name of a caller holding the service token
KEY_PREFIX = "reoi_"
_NAME = re.compile(r"^[A-Za-z0-9._-]{1,64}$")
_HEX = re.compile(r"^[0-9a-f]{64}$")
# OpenAPI only: routes declare the bearer scheme (for /docs and schemathesis); AuthGuard does the checking
BEARER_DOC = Security(HTTPBearer(auto_error=False, description="a robot API key (gateway) or the service token (stages)"))


def sha256_hex(value: str) -> str:
    return hashlib.sha256(value.encode("utf-8")).hexdigest()


def new_secret() -> str:
    """A fresh key or token: 'reoi_' + 43 url-safe characters (256 bits)."""
    return KEY_PREFIX + secrets.token_urlsafe(32)


def valid_key_name(name: str) -> bool:
    return bool(_NAME.match(name))


class CredentialError(RuntimeError):
    """A credentials file is missing, unreadable or holds nothing usable."""


class _CachedFile:
    """A small file parsed again only when its (inode, size, mtime) changes."""

    def __init__(self, path: Path, parse):
        self.path, self._parse = Path(path), parse
        self._lock = threading.Lock()
        self._stamp: tuple | None = None
        self._value = None

    def get(self):
        """-> the parsed value; CredentialError if the file is missing or unusable."""
        try:
            stat = os.stat(self.path)
        except OSError as exc:
            raise CredentialError(f"{self.path}: {exc.strerror or exc} (create it with `reoi keys init`)") from None
        stamp = (stat.st_ino, stat.st_size, stat.st_mtime_ns)
        with self._lock:
            if stamp != self._stamp:
                try:
                    text = self.path.read_text(encoding="utf-8")
                except (OSError, UnicodeDecodeError) as exc:
                    raise CredentialError(f"{self.path}: cannot read it: {exc}") from None
                self._value, self._stamp = self._parse(text, self.path), stamp
            return self._value


def parse_keys(text: str, path: Path | str = "keys") -> list[tuple[str, str]]:
    """`name:sha256-hex` lines -> [(name, hash)]; malformed lines are skipped (logged by number, not content)."""
    keys = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        name, _, digest = line.partition(":")
        if not valid_key_name(name) or not _HEX.match(digest.lower()):
            log.warning("%s line %d is not `name:sha256-hex`; ignored", path, number)
            continue
        keys.append((name, digest.lower()))
    return keys


def parse_token(text: str, path: Path | str = "token") -> str:
    token = text.strip()
    if len(token) < 16 or any(c.isspace() for c in token):
        raise CredentialError(f"{path}: the service token must be one word of at least 16 characters")
    return token


def read_service_token(path: Path) -> str:
    """The clear service token in `path` (the gateway sends it); CredentialError if missing or unusable."""
    return _CachedFile(path, parse_token).get()


class Authenticator:
    """Checks presented bearer credentials against the keys file and the service token file."""

    def __init__(self, api_keys_file: Path, service_token_file: Path):
        self._keys = _CachedFile(api_keys_file, parse_keys)
        self._token = _CachedFile(service_token_file, parse_token)

    def robot(self, presented: str) -> str | None:
        """The name of the robot key `presented` is, or None. Every stored hash is compared."""
        digest = sha256_hex(presented)
        found = None
        for name, stored in self._keys.get():
            if hmac.compare_digest(digest, stored) and found is None:
                found = name
        return found

    def service(self, presented: str) -> bool:
        return hmac.compare_digest(sha256_hex(presented), sha256_hex(self._token.get()))

    def problem(self, robot_facing: bool) -> str | None:
        """Why this process cannot authenticate anyone (for /readyz), or None."""
        try:
            self._token.get()
            if robot_facing:
                self._keys.get()  # an empty keys file is allowed: nobody gets in until `reoi keys add`
            return None
        except CredentialError as exc:
            return str(exc)


def bearer(headers: Headers) -> str | None:
    """The credential of an `Authorization: Bearer <credential>` header, or None."""
    scheme, _, credential = headers.get("authorization", "").partition(" ")
    credential = credential.strip()
    return credential if scheme.lower() == "bearer" and credential else None


@dataclass(frozen=True)
class Policy:
    robot_facing: bool        # gateway: robot keys on its routes; stages: the service token
    open_ops: bool = False    # /docs, /openapi.json, /metrics without credentials


class AuthGuard:
    """Pure ASGI middleware: 401 for requests without the credential their path needs."""

    def __init__(self, app: ASGIApp, authenticator: Authenticator, policy: Policy):
        self.app, self.auth, self.policy = app, authenticator, policy

    def _client(self, path: str, credential: str | None) -> tuple[bool, str | None, str]:
        """-> (allowed, client name, reason when refused)."""
        if path in OPEN_PATHS or (self.policy.open_ops and path in OPS_PATHS):
            return True, None, ""
        if credential is None:
            return False, None, "missing bearer credential"
        try:
            if self.policy.robot_facing:
                if (name := self.auth.robot(credential)) is not None:
                    return True, name, ""
                if path in OPS_PATHS and self.auth.service(credential):  # an operator's scraper may hold the token
                    return True, SERVICE_CLIENT, ""
            elif self.auth.service(credential):
                return True, SERVICE_CLIENT, ""
        except CredentialError as exc:
            log.error("cannot authenticate: %s", exc)
            return False, None, "this service has no usable credentials configured"
        return False, None, "invalid credential"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":   # no route speaks it; refuse rather than let it past the check
            await send({"type": "websocket.close", "code": 1008})
            return
        if scope["type"] != "http":        # lifespan
            await self.app(scope, receive, send)
            return
        allowed, name, reason = self._client(scope["path"], bearer(Headers(scope=scope)))
        state = scope.setdefault("state", {})
        state["client_name"] = name
        if allowed:
            await self.app(scope, receive, send)
            return
        log.warning("401 %s %r: %s", scope.get("method"), scope["path"][:200], reason)  # %r: a path cannot forge lines
        await unauthorized(reason, state.get("request_id"))(scope, receive, send)


def unauthorized(reason: str, request_id: str | None = None):
    from fastapi.responses import JSONResponse

    body = ErrorResponse(error="unauthorized", detail=[ErrorDetail(field="authorization", message=reason)],
                         request_id=request_id)
    challenge = 'Bearer realm="reoi"' + ('' if reason.startswith("missing") else ', error="invalid_token"')
    return JSONResponse(status_code=401, content=body.model_dump(), headers={"WWW-Authenticate": challenge})


# ---- files: `reoi keys init` / `reoi keys add` -------------------------------------------------------


def _write_private(path: Path, text: str) -> None:
    """Create `path` with mode 0600 (fails if it exists) and write `text`, fsynced."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())


def init_files(api_keys_file: Path, service_token_file: Path) -> list[Path]:
    """Create the keys file (empty) and the service token if missing; -> the paths created. Idempotent."""
    created = []
    if not Path(api_keys_file).exists():
        _write_private(Path(api_keys_file), "# reoi robot API keys: name:sha256-hex, one per line\n")
        created.append(Path(api_keys_file))
    if not Path(service_token_file).exists():
        _write_private(Path(service_token_file), new_secret() + "\n")
        created.append(Path(service_token_file))
    for path in (Path(api_keys_file), Path(service_token_file)):
        os.chmod(path, 0o600)
    return created


def add_key(api_keys_file: Path, name: str) -> str:
    """Append a new key's hash under `name`; -> the clear key (shown once, stored nowhere)."""
    if not valid_key_name(name):
        raise ValueError(f"key name {name!r} must match {_NAME.pattern}")
    path = Path(api_keys_file)
    if path.exists() and any(existing == name for existing, _ in parse_keys(path.read_text(encoding="utf-8"), path)):
        raise ValueError(f"a key named {name!r} already exists in {path}")
    if not path.exists():
        _write_private(path, "")
    key = new_secret()
    with path.open("a", encoding="utf-8") as handle:
        handle.write(f"{name}:{sha256_hex(key)}\n")
        handle.flush()
        os.fsync(handle.fileno())
    os.chmod(path, 0o600)
    return key
