"""Moved: `LocalStages` lives with the gateway (gateway/local.py); this name is kept for old imports."""

from gateway.local import SERVING, LocalStages, load_serving  # noqa: F401
