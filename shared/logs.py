"""Logging with a request id carried across every hop (header `X-Request-ID`)."""

from __future__ import annotations

import contextvars
import logging
import uuid

REQUEST_ID_HEADER = "X-Request-ID"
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
