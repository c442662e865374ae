"""What the `reoi` CLI prints when something goes wrong: one red line that says what to do.

`ReoiGroup` is the click group class of the top-level typer app (reoi/cli.py), so every command and
sub-app goes through its `main`: a bad option, a missing file, nothing listening at a URL, a port in
use, a checkpoint that does not fit, ... each becomes one line on stderr and exit status 1 (2 for
usage errors). `reoi --debug ...` or REOI_LOG_LEVEL=debug re-raises instead, with the traceback.
Commands raise `CliError` for conditions they detect themselves; `explain` maps everything else.
"""

from __future__ import annotations

import errno
import json
import os
import sys
from pathlib import Path

import typer
from typer.core import TyperGroup

_GROUPS = (BaseExceptionGroup,) if sys.version_info >= (3, 11) else ()  # noqa: F821 (a builtin from 3.11)

MAX_CHARS = 400     # a longer message is cut (one line on a terminal, give or take wrapping)
DEBUG_HINT = "rerun as `reoi --debug ...` for the traceback"


class CliError(Exception):
    """A user-caused error whose message already says what to do."""


class _State:
    debug = False   # set by the top-level --debug option (reoi/cli.py)


state = _State()


def debug_wanted() -> bool:
    """--debug, or REOI_LOG_LEVEL=debug (environment or .env)."""
    if state.debug:
        return True
    level = os.environ.get("REOI_LOG_LEVEL")
    if level is None:
        try:
            from shared.settings import Settings

            level = Settings().log_level
        except Exception:  # an invalid setting is reported by the command itself
            level = ""
    return level.strip().lower() == "debug"


def _leaf(exc: BaseException) -> BaseException:
    """The first real error inside exception groups (anyio / asyncio task groups)."""
    while _GROUPS and isinstance(exc, _GROUPS) and exc.exceptions:
        exc = exc.exceptions[0]
    return exc


def _one_line(text: str) -> str:
    line = " ".join(text.split())
    return line if len(line) <= MAX_CHARS else line[: MAX_CHARS - 1] + "…"


def _url_of(exc) -> str:
    try:
        return str(exc.request.url.copy_with(path="/", query=None)).rstrip("/")
    except RuntimeError:  # httpx raises when the error carries no request
        return "the service's URL"


def _http(exc) -> str | None:
    import httpx

    if isinstance(exc, (httpx.ConnectError, httpx.ConnectTimeout)):
        return (f"nothing is listening at {_url_of(exc)}: start the services (`reoi up`), or point --gateway / "
                f"REOI_<SERVICE>_URL at running ones")
    if isinstance(exc, httpx.TimeoutException):
        return f"{_url_of(exc)} did not answer in time: check that service's log, or raise REOI_STAGE_TIMEOUT_S"
    if isinstance(exc, httpx.HTTPStatusError):
        return (f"{exc.request.url} answered {exc.response.status_code}: {exc.response.text[:200]} "
                f"(check the request, or that service's log)")
    if isinstance(exc, httpx.HTTPError):
        return f"HTTP error talking to {_url_of(exc)}: {exc} (is the URL right?)"
    return None


def _validation(exc) -> str:
    first = exc.errors()[0]
    field = ".".join(str(p) for p in first.get("loc", ()))
    if exc.title == "Settings":
        return f"invalid setting REOI_{field.upper()}: {first['msg']} (fix the environment variable or .env)"
    return f"invalid {exc.title} field {field or '(value)'}: {first['msg']}"


def _os(exc: OSError) -> str | None:
    where = f" {exc.filename}" if exc.filename else ""
    if isinstance(exc, FileNotFoundError):
        if not exc.filename:
            return f"{exc} (check the path)"
        return f"no such file or folder:{where} (check the path; relative paths start at {Path.cwd()})"
    if isinstance(exc, IsADirectoryError):
        return f"expected a file, got the folder{where}: give the file inside it"
    if isinstance(exc, NotADirectoryError):
        return f"expected a folder, got the file{where}: give its folder"
    if isinstance(exc, PermissionError):
        return f"permission denied:{where} (choose a path you can write, e.g. under out/)"
    if exc.errno == errno.EADDRINUSE:
        return f"the port is already in use ({exc.strerror}): stop the process holding it, or choose another --port"
    return None


def explain(exc: BaseException) -> str:
    """One line (no newline) that says what went wrong and what to do about it."""
    from pydantic import ValidationError

    from reoi.stack import StackError
    from shared.checkpoints import CheckpointMismatch

    exc = _leaf(exc)
    text = str(exc)
    if isinstance(exc, CliError):
        message = text
    elif isinstance(exc, StackError):
        lines = [line for line in text.splitlines() if line.strip()]
        message = lines[0].rstrip(":") + (f"; its log ends: {lines[-1].strip()}" if len(lines) > 1 else "")
    elif isinstance(exc, ValidationError):
        message = _validation(exc)
    elif isinstance(exc, json.JSONDecodeError):
        message = f"not valid JSON ({exc}): check the file"
    elif isinstance(exc, CheckpointMismatch):
        message = f"{text} (give a checkpoint folder that `reoi train ...` wrote for this model)"
    elif isinstance(exc, OSError) and (found := _os(exc)):
        message = found
    elif (found := _http(exc)) is not None:
        message = found
    else:
        message = f"{type(exc).__name__}: {text.splitlines()[0] if text else '(no message)'} ({DEBUG_HINT})"
    return _one_line(message)


def is_usage_error(exc: BaseException) -> bool:
    """A click-style error of the command line (typer vendors click, so matched by shape, not class)."""
    return callable(getattr(exc, "format_message", None)) and isinstance(getattr(exc, "exit_code", None), int)


def usage_line(exc) -> str:
    ctx = getattr(exc, "ctx", None)
    hint = f" (see `{ctx.command_path} --help`)" if ctx is not None and getattr(ctx, "command_path", None) else ""
    return _one_line(exc.format_message() + hint)


def report(message: str) -> None:
    """Print `error: message` in red on stderr, as one line."""
    from rich.console import Console
    from rich.text import Text

    Console(stderr=True, soft_wrap=True, highlight=False).print(Text(f"error: {message}", style="red"))


class ReoiGroup(TyperGroup):
    """The top-level group: runs the command, turns what it raises into one red line and an exit status."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        state.debug = False
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except typer.Abort:
            report("aborted")
            sys.exit(1)
        except Exception as exc:
            if is_usage_error(exc):
                if exc.format_message():   # no_args_is_help has printed the help already
                    report(usage_line(exc))
                sys.exit(exc.exit_code)
            if debug_wanted():
                raise
            report(explain(exc))
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)
