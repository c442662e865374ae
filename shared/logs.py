"""Logging with a request id carried across every hop (header `X-Request-ID`).

A client's id is accepted only if it is 1-128 characters of [A-Za-z0-9._:-] (`accept_request_id`;
anything else is replaced by a new id), and log lines show the id with any other character replaced
by `?`, so a request id can never forge log text.

Two line formats (settings.log_format): `text`, `time level service [request id] logger: message`, and
`json`, one JSON object per line (python-json-logger) with the same fields as keys, for a log shipper.
"""

from __future__ import annotations

import contextvars
import logging
import re
import uuid

REQUEST_ID_HEADER = "X-Request-ID"
LOG_FORMATS = ("text", "json")
REQUEST_ID_MAX = 128
_VALID_ID = re.compile(r"[A-Za-z0-9._:-]{1,%d}" % REQUEST_ID_MAX)
_UNSAFE = re.compile(r"[^A-Za-z0-9._:-]")
_request_id: contextvars.ContextVar[str | None] = contextvars.ContextVar("request_id", default=None)


def new_request_id() -> str:
    return uuid.uuid4().hex[:16]


def valid_request_id(value: str | None) -> bool:
    return value is not None and _VALID_ID.fullmatch(value) is not None


def accept_request_id(value: str | None) -> str:
    """The client's X-Request-ID if it is valid, else a new id."""
    return value if valid_request_id(value) else new_request_id()


def loggable(value: str) -> str:
    """`value` with every character outside the request-id charset as `?`, at most REQUEST_ID_MAX long."""
    return _UNSAFE.sub("?", value[:REQUEST_ID_MAX])


def current_request_id() -> str | None:
    return _request_id.get()


def set_request_id(value: str | None) -> contextvars.Token:
    return _request_id.set(value)


def reset_request_id(token: contextvars.Token) -> None:
    _request_id.reset(token)


class _RequestIdFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        rid = _request_id.get()
        record.request_id = "-" if rid is None else loggable(rid)
        return True


def _formatter(service: str, fmt: str) -> logging.Formatter:
    if fmt == "json":
        from pythonjsonlogger.core import RESERVED_ATTRS
        from pythonjsonlogger.json import JsonFormatter

        return JsonFormatter(
            ["asctime", "levelname", "name", "request_id", "message"], static_fields={"service": service},
            rename_fields={"asctime": "time", "levelname": "level", "name": "logger"},
            reserved_attrs=[*RESERVED_ATTRS, "color_message"],  # uvicorn's ANSI-coloured copy of the message
        )
    if fmt != "text":
        raise ValueError(f"unknown log format {fmt!r}; known: {', '.join(LOG_FORMATS)}")
    return logging.Formatter(f"%(asctime)s %(levelname)s {service} [%(request_id)s] %(name)s: %(message)s")


def configure_logging(service: str, level: str = "info", fmt: str = "text") -> logging.Logger:
    """One root handler printing every line with the request id, in `fmt` (text | json); idempotent
    (a second call with another format or service switches the handler's formatter)."""
    root = logging.getLogger()
    handler = next((h for h in root.handlers if getattr(h, "_reoi", False)), None)
    if handler is None:
        handler = logging.StreamHandler()
        handler._reoi = True  # type: ignore[attr-defined]
        handler.addFilter(_RequestIdFilter())
        root.addHandler(handler)
    handler.setFormatter(_formatter(service, fmt))
    root.setLevel(level.upper())
    # httpx logs every request it sends at INFO (a line per stage call, and per request of the in-process
    # benchmark); the request metrics and our own lines say the same: keep httpx's for debug
    logging.getLogger("httpx").setLevel(logging.DEBUG if level.upper() == "DEBUG" else logging.WARNING)
    return logging.getLogger(f"reoi.{service}")
