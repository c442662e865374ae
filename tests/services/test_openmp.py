"""The torch services make OpenMP workers sleep while they wait (services.openmp), before torch is imported."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from shared.settings import Settings
from services.openmp import sleeping_openmp_workers


def test_load_backend_sets_the_passive_policy_unless_one_is_set(monkeypatch):
    from services.depth import backends as depth_backends
    from services.world_model import backends as wm_backends

    for module in (wm_backends, depth_backends):
        monkeypatch.setattr(module, "load_registered", lambda *args: "loaded")
        monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
        assert module.load_backend(Settings()) == "loaded"
        assert os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
        monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
        module.load_backend(Settings())
        assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"


@pytest.mark.slow
def test_it_comes_before_torch_in_a_fresh_process():
    code = ("import sys; from services.openmp import sleeping_openmp_workers as s; import services.world_model.app, "
            "services.depth.app; a = s(); import torch; b = s(); print(a, b)")
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["True", "False"]  # the service apps do not import torch before the backend loads


def test_an_explicit_policy_wins(monkeypatch):
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    sleeping_openmp_workers()
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"
