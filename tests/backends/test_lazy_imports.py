"""Importing the backend registries and the learned backends' modules imports no heavy library."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from shared.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
MODULES = [
    "services.world_model.backends", "services.world_model.backends.dino_wm",
    "services.segmentation.backends", "services.segmentation.backends.sam2",
    "services.segmentation.backends.grounding_dino", "services.inpainting.backends",
    "services.inpainting.backends.learned", "services.depth.backends", "services.depth.backends.depth_anything",
]


def test_backend_modules_import_no_heavy_library():
    code = ("import sys\n" + "".join(f"import {m}\n" for m in MODULES) +
            "print(sorted(m for m in ('torch', 'sam2', 'transformers', 'diffusers', 'hydra') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("service,backend,setting", [
    ("segmentation", "sam2", "REOI_SEGMENTATION_SAM2_CHECKPOINT"),
    ("inpainting", "learned", "REOI_INPAINTING_MODEL_PATH"),
    ("depth", "depth_anything", "REOI_DEPTH_ANYTHING_PATH"),
    ("world_model", "dino_wm", "REOI_WORLD_MODEL_TRUST_PICKLE"),
])
def test_registries_know_the_backends_and_name_the_missing_setting(service, backend, setting, tmp_path, monkeypatch):
    import importlib

    monkeypatch.setattr(sys, "path", list(sys.path))        # dino_wm puts its source folder on sys.path

    registry = importlib.import_module(f"services.{service}.backends")
    assert backend in registry.KNOWN_BACKENDS
    settings = Settings(**{f"{service}_backend": backend, "world_model_checkpoint": tmp_path})
    if service == "world_model":           # a folder with hydra.yaml and a checkpoint, not trusted
        from tests.backends.conftest import hydra_config
        import yaml

        (tmp_path / "hydra.yaml").write_text(yaml.safe_dump(hydra_config(normalize_action=False)))
        (tmp_path / "checkpoints").mkdir()
        (tmp_path / "checkpoints" / "model_1.pth").write_bytes(b"")
        (tmp_path / "src" / "models").mkdir(parents=True)
        settings = settings.model_copy(update={"world_model_dino_wm_src": tmp_path / "src"})
    with pytest.raises(Exception, match=setting):
        registry.load_backend(settings)
