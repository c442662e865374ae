"""Reproducible installs: the hash-checked locks in requirements/ and what installs from them
(make and CI: dev.lock; the Docker images: runtime.lock, pytorch-cpu.lock). Offline: the files only."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
REQUIREMENTS = ROOT / "requirements"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
LOCKS = ("dev.lock", "runtime.lock", "pytorch-cpu.lock")


def pins(lock: str) -> dict[str, str]:
    """name -> pinned version; every requirement must be `name==version` with sha256 hashes."""
    text = (REQUIREMENTS / lock).read_text()
    found = {}
    for block in re.split(r"\n(?=[A-Za-z0-9])", text):
        head = block.split("\n", 1)[0]
        if not head or head.startswith("#"):
            continue
        match = re.match(r"^([A-Za-z0-9._-]+)==([^\s;]+)( ; [^\\]+)? \\$", head)  # optional marker
        assert match, f"{lock}: not an exact pin: {head!r}"
        assert re.search(r"--hash=sha256:[0-9a-f]{64}", block), f"{lock}: {head} has no hash"
        found[canonicalize_name(match.group(1))] = match.group(2)
    return found


def names(requirements: list[str]) -> set[str]:
    return {canonicalize_name(r.name) for r in map(Requirement, requirements) if r.marker is None or r.marker.evaluate()}


@pytest.mark.parametrize("lock", LOCKS)
def test_every_lock_line_is_an_exact_pin_with_hashes(lock):
    assert len(pins(lock)) >= 5


def test_dev_lock_covers_runtime_dev_otel_torch_and_ray():
    extras = PYPROJECT["optional-dependencies"]
    wanted = names(PYPROJECT["dependencies"] + extras["dev"] + extras["otel"] + extras["torch"] + extras["ray"])
    assert wanted <= set(pins("dev.lock")), wanted - set(pins("dev.lock"))


def test_runtime_lock_covers_the_runtime_without_torch():
    runtime = pins("runtime.lock")
    assert names(PYPROJECT["dependencies"]) <= set(runtime)
    assert "torch" not in runtime and "matplotlib" in runtime, "bench reports need matplotlib at run time"


def test_torch_is_the_exact_cpu_build_everywhere_it_is_locked():
    for lock in ("dev.lock", "pytorch-cpu.lock"):
        assert pins(lock)["torch"] == "2.13.0+cpu", lock
    assert PYPROJECT["optional-dependencies"]["torch"] == ["torch==2.13.0"]


@pytest.mark.parametrize("lock", ["runtime.lock", "pytorch-cpu.lock"])
def test_the_image_locks_agree_with_the_dev_lock(lock):
    dev = pins("dev.lock")
    assert {name: dev.get(name) for name in pins(lock)} == pins(lock)


def test_make_installs_from_the_lock_and_the_project_without_deps():
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^LOCK\s*:=\s*requirements/dev\.lock$", makefile, re.M)
    assert re.search(r"^\$\(STAMP\): pyproject\.toml \$\(LOCK\)$", makefile, re.M), "a new lock reinstalls"
    installs = [line.strip() for line in makefile.splitlines() if "pip install" in line]
    assert installs == ["$(PY) -m pip install -q --require-hashes -r $(LOCK)", "$(PY) -m pip install -q --no-deps -e ."]
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_the_dockerfile_installs_only_locked_or_pinned_packages():
    text = (ROOT / "docker" / "Dockerfile").read_text()
    installs = [line.strip().removeprefix("RUN ").rstrip("; \\") for line in text.splitlines() if "pip install" in line]
    assert "pip install --require-hashes -r requirements/runtime.lock" in installs
    assert "pip install --no-deps -e ." in installs
    for line in installs:
        assert "--require-hashes" in line or "--no-deps" in line or line.endswith("torch==2.13.0"), line
    assert re.search(r"^ARG TORCH_VARIANT=cpu$", text, re.M), "CPU wheels unless asked otherwise"
    assert text.index("requirements/runtime.lock") < text.index("pip install --no-deps -e ."), "locked deps first"
