"""Logging with a request id carried across every hop (header `X-Request-ID`).

Two line formats (settings.log_format): `text`, `time level service [request id] logger: message`, and
`json`, one JSON object per line (python-json-logger) with the same fields as keys, for a log shipper.
"""

from __future__ import annotations

import contextvars
import logging
import uuid

REQUEST_ID_HEADER = "X-Request-ID"
LOG_FORMATS = ("text", "json")
_request_id: contextvars.ContextVar[str | None] = contextvars.ContextVar("request_id", default=None)


def new_request_id() -> str:
    return uuid.uuid4().hex[:16]


def current_request_id() -> str | None:
    return _request_id.get()


def set_request_id(value: str | None) -> contextvars.Token:
    return _request_id.set(value)


def reset_request_id(token: contextvars.Token) -> None:
    _request_id.reset(token)


class _RequestIdFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        record.request_id = _request_id.get() or "-"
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
    return logging.getLogger(f"reoi.{service}")
