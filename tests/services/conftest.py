"""Helpers for the service tests: fake backends, app clients, wire encoding."""

from __future__ import annotations

import re
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from fastapi.testclient import TestClient

from shared.constants import IMAGE_SIZE
from shared.settings import Settings
from shared.tensors import encode_array
from tests.auth_fixtures import SERVICE_HEADERS


def tensor_json(array: np.ndarray) -> dict:
    return encode_array(array).model_dump()


def frames(n: int, seed: int = 0) -> np.ndarray:
    """n,H,W,3 uint8 random frames."""
    return np.random.default_rng(seed).integers(0, 256, (n, IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)


def error_fields(response) -> list[str]:
    return [d["field"] for d in response.json()["detail"]]


def join_loader(service: str, timeout_s: float = 60) -> None:
    """Wait for the service's background backend-loading thread (shared.service) to finish."""
    for thread in threading.enumerate():
        if thread.name == f"{service}-load":
            thread.join(timeout_s)


@contextmanager
def client_with_backend(create_app: Callable, backend: object, **settings) -> Iterator[TestClient]:
    """A TestClient over create_app(Settings(**settings)) with `backend` preset (nothing loads)."""
    app = create_app(Settings(**settings))
    app.state.backend = backend
    with TestClient(app, headers=SERVICE_HEADERS) as client:
        yield client


def check_readiness_waits_for_backend(create_app: Callable, service: str, backend: object, probe: Callable) -> None:
    """/healthz at once, /readyz 503 (and `probe(client)` 503) until the loader returns, then 200."""
    release = threading.Event()

    def loader(settings: Settings) -> object:
        release.wait(30)
        return backend

    with TestClient(create_app(Settings(), loader=loader), headers=SERVICE_HEADERS) as client:
        assert client.get("/healthz").json() == {"service": service, "alive": True}
        not_ready = client.get("/readyz")
        assert not_ready.status_code == 503 and not_ready.json()["ready"] is False
        assert probe(client).status_code == 503
        release.set()
        join_loader(service)
        ready = client.get("/readyz")
        assert ready.status_code == 200, ready.text
        assert ready.json()["backend"] == backend.name
        assert probe(client).status_code == 200
        metrics = client.get("/metrics")
        assert metrics.status_code == 200
        for status in ("503", "200"):  # the probe, counted under its route with the status it got
            line = rf'reoi_requests_total{{path="/v1/[a-z_]+",service="{service}",status="{status}"}} 1.0'
            assert re.search(line, metrics.text), metrics.text


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
