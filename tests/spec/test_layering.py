"""The layering of issue 12: serving code reads shapes from the spec and never needs the simulator.

- Serving code (gateway/, and services/* except TRAINING modules) never imports `sim` (not even inside a
  function), nor a service's training or evaluation code; services/ never import the gateway.
- Every service and the gateway start, and `reoi serve` runs, with `sim` absent (as in the serving images).
- No serving module takes an image size, action dim, action bounds, proprio dim or plan limit from
  shared.constants: those are the spec's.
- The serving image targets (light, torch) do not copy sim/; the bench target does.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# A service's training and evaluation code (may import sim/; serving never imports it).
TRAINING = re.compile(r"^(cli|train|train_\w+|evaluate|evaluate_\w+|data|augment|novelty_build|trust_cli)\.py$")
SPEC_CONSTANTS = {"IMAGE_SIZE", "ACTION_DIM", "ACTION_LOW", "ACTION_HIGH", "PROPRIO_DIM", "MAX_PLANS", "MAX_PLAN_STEPS"}
APPS = ["gateway.app", *(f"services.{s}.app" for s in ("world_model", "segmentation", "inpainting", "depth", "verifier"))]


def _module(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts)


def serving_files() -> list[Path]:
    files = sorted((ROOT / "gateway").rglob("*.py")) + sorted((ROOT / "services").rglob("*.py"))
    return [p for p in files if not TRAINING.match(p.name)]


def training_modules() -> set[str]:
    return {_module(p) for p in (ROOT / "services").rglob("*.py") if TRAINING.match(p.name)}


def imports(path: Path) -> list[tuple[str, list[str]]]:
    """Every import in the file, at any depth: (module, names imported from it)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, []) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.module, [alias.name for alias in node.names]))
    return found


def test_serving_code_never_imports_the_simulator_or_training_code():
    training, bad = training_modules(), []
    for path in serving_files():
        for module, names in imports(path):
            top = module.split(".")[0]
            if top == "sim" or module in training or any(f"{module}.{n}" in training for n in names):
                bad.append(f"{path.relative_to(ROOT)}: {module}")
            if top == "gateway" and path.is_relative_to(ROOT / "services"):
                bad.append(f"{path.relative_to(ROOT)}: {module} (a service reaching into the gateway)")
    assert bad == []


def test_evaluation_code_does_not_reach_into_the_gateway():
    bad = [f"{p.relative_to(ROOT)}: {m}" for p in (ROOT / "services").rglob("*.py") for m, _ in imports(p)
           if m.split(".")[0] == "gateway"]
    assert bad == []


def test_no_serving_module_reads_shapes_or_bounds_from_constants():
    bad = [f"{p.relative_to(ROOT)}: {sorted(set(names) & SPEC_CONSTANTS)}" for p in serving_files()
           for module, names in imports(p) if module == "shared.constants" and set(names) & SPEC_CONSTANTS]
    assert bad == []


def test_the_apps_and_reoi_serve_run_without_the_simulator():
    code = f"""
import importlib, sys
class NoSim:
    def find_spec(self, name, path=None, target=None):
        if name == "sim" or name.startswith("sim."):
            raise ModuleNotFoundError("No module named 'sim'", name="sim")
sys.meta_path.insert(0, NoSim())
from shared.settings import Settings
for name in {APPS!r}:
    importlib.import_module(name).create_app(Settings())
training = {sorted(training_modules())!r}
print(sorted(m for m in sys.modules if m == "sim" or m.startswith("sim.") or m in training))
from typer.testing import CliRunner   # the CLI (it has `reoi train`) after the check
from reoi.cli import app
result = CliRunner().invoke(app, ["serve", "--help"])
assert result.exit_code == 0, result.output
assert "bench" not in CliRunner().invoke(app, ["--help"]).output.split("Commands")[-1].split()
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"     # the apps loaded neither sim nor training code


def _stage(text: str, target: str) -> str:
    """The lines of one FROM ... AS target stage of the Dockerfile."""
    stages = re.split(r"^(?=FROM )", text, flags=re.M)
    return next(s for s in stages if re.match(rf"FROM \S+ AS {target}$", s, re.M))


@pytest.mark.parametrize("target", ["base", "light", "torch"])
def test_serving_images_do_not_copy_the_simulator(target):
    stage = _stage((ROOT / "docker" / "Dockerfile").read_text(), target)
    assert not re.search(r"^COPY .*\bsim\b", stage, re.M), stage


def test_the_bench_image_has_the_simulator():
    stage = _stage((ROOT / "docker" / "Dockerfile").read_text(), "bench")
    assert stage.startswith("FROM torch AS bench") and re.search(r"^COPY sim \./sim$", stage, re.M)


@pytest.mark.parametrize("service", ["world_model", "segmentation", "inpainting", "depth", "verifier"])
def test_each_service_keeps_its_backends_in_one_registry(service):
    """name -> "module:attr", every entry importable; no serving module picks a backend by comparing names."""
    import importlib

    registry = importlib.import_module(f"services.{service}.backends")
    assert registry.KNOWN_BACKENDS == tuple(registry.BACKENDS)
    for name, target in registry.BACKENDS.items():
        module, _, attr = target.partition(":")
        assert callable(getattr(importlib.import_module(module), attr)), (name, target)
    chooses = re.compile(rf"{service}_backend\s*(==|!=|in\b)")
    bad = [str(p.relative_to(ROOT)) for p in serving_files()
           if p.parent.name != "backends" and chooses.search(p.read_text())]
    assert bad == []
