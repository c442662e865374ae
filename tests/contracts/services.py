"""The real stage services in this process: each one's ASGI app with its embedded backend loaded."""

from __future__ import annotations

import importlib

from fastapi import FastAPI

from shared.settings import Settings


def service_app(service: str, settings: Settings) -> FastAPI:
    """services.<service>.app.create_app(settings) with its backend loaded now (no lifespan needed)."""
    app = importlib.import_module(f"services.{service}.app").create_app(settings)
    app.state.backend = importlib.import_module(f"services.{service}.backends").load_backend(settings)
    return app
