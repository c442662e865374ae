"""Logging with a request id carried across every hop (header `X-Request-ID`).

A client's id is accepted only if it is 1-128 characters of [A-Za-z0-9._:-] (`accept_request_id`;
anything else is replaced by a new id), and log lines show the id with any other character replaced
by `?`, so a request id can never forge log text."""

from __future__ import annotations

import contextvars
import logging
import re
import uuid

REQUEST_ID_HEADER = "X-Request-ID"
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


def configure_logging(service: str, level: str = "info") -> logging.Logger:
    """Root handler printing `time level service [request id] message`; idempotent."""
    root = logging.getLogger()
    if not any(getattr(h, "_reoi", False) for h in root.handlers):
        handler = logging.StreamHandler()
        handler._reoi = True  # type: ignore[attr-defined]
        handler.addFilter(_RequestIdFilter())
        handler.setFormatter(
            logging.Formatter(f"%(asctime)s %(levelname)s {service} [%(request_id)s] %(name)s: %(message)s")
        )
        root.addHandler(handler)
    root.setLevel(level.upper())
    return logging.getLogger(f"reoi.{service}")
