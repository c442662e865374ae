"""The torch services set OpenMP up before torch is imported (services.openmp): sleeping workers, and every thread's
default team size."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from shared.settings import Settings
from services.openmp import openmp_before_torch

OMP = ("OMP_WAIT_POLICY", "OMP_NUM_THREADS")


@pytest.mark.parametrize("service", ["world_model", "depth", "segmentation", "inpainting"])
def test_load_backend_sets_them_unless_they_are_set(service, monkeypatch):
    import importlib

    module = importlib.import_module(f"services.{service}.backends")
    monkeypatch.setattr(module, "load_registered", lambda *args: "loaded")
    for name in OMP:
        monkeypatch.delenv(name, raising=False)
    assert module.load_backend(Settings(torch_threads=3)) == "loaded"
    assert (os.environ["OMP_WAIT_POLICY"], os.environ["OMP_NUM_THREADS"]) == ("PASSIVE", "3")
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    monkeypatch.setenv("OMP_NUM_THREADS", "5")
    module.load_backend(Settings())
    assert (os.environ["OMP_WAIT_POLICY"], os.environ["OMP_NUM_THREADS"]) == ("ACTIVE", "5")


def test_the_world_model_uses_its_own_thread_count(monkeypatch):
    from services.world_model import backends

    monkeypatch.setattr(backends, "load_registered", lambda *args: "loaded")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    backends.load_backend(Settings(torch_threads=1, world_model_torch_threads=2))
    assert os.environ["OMP_NUM_THREADS"] == "2"


@pytest.mark.slow
def test_it_comes_before_torch_in_a_fresh_process():
    code = ("import sys; from services.openmp import openmp_before_torch as s; import services.world_model.app, "
            "services.depth.app; a = s(1); import torch; b = s(1); print(a, b)")
    env = {k: v for k, v in os.environ.items() if k not in OMP}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["True", "False"]  # the service apps do not import torch before the backend loads


@pytest.mark.slow
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="a thread's default team is the core count: needs >= 2 cores")
def test_a_thread_started_after_loading_gets_the_process_count_not_every_core():
    """torch.set_num_threads(1) on the loading thread does not reach a thread started later (OpenMP's count, which
    MKL follows, is per thread); OMP_NUM_THREADS, set before torch loads, does. Read with libgomp's own
    omp_get_max_threads in the new thread (torch's parallel_info would first set the count up itself)."""
    code = ("import ctypes, sys, threading; from services.openmp import openmp_before_torch as s\n"
            "if sys.argv[1] == 'set': s(1)\n"
            "import torch; torch.set_num_threads(1)\n"
            "gomp = [line.split()[-1] for line in open('/proc/self/maps') if 'libgomp' in line]\n"
            "if not gomp: print('none'); raise SystemExit\n"
            "seen = []; t = threading.Thread(target=lambda: seen.append(ctypes.CDLL(gomp[0]).omp_get_max_threads()))\n"
            "t.start(); t.join(); print(seen[0])")
    env = {k: v for k, v in os.environ.items() if k not in OMP}

    def new_thread_team(mode: str) -> str:
        out = subprocess.run([sys.executable, "-c", code, mode], env=env, capture_output=True, text=True, timeout=120,
                             check=True)
        return out.stdout.split()[-1]

    unset = new_thread_team("unset")
    if unset == "none":
        pytest.skip("this torch does not run on libgomp")
    assert int(unset) == os.cpu_count()   # the hazard this guards against
    assert new_thread_team("set") == "1"


def test_explicit_values_win(monkeypatch):
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    openmp_before_torch(1)
    assert (os.environ["OMP_WAIT_POLICY"], os.environ["OMP_NUM_THREADS"]) == ("ACTIVE", "4")
