"""One backend registry per service: name -> "module:attr", imported only when that backend is chosen.

`attr` is a class with a `from_settings(settings)` classmethod, a class built without arguments, or a
factory function taking the settings. Adding a backend is a file plus one line in its service's
`backends/__init__.py` registry (and its settings fields).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Callable


def load_registered(service: str, registry: dict[str, str], name: str, settings: Any) -> Any:
    """The backend `name` of `service` built from `settings`; an unknown name -> ValueError listing the known."""
    if name not in registry:
        raise ValueError(f"unknown {service}_backend {name!r} (REOI_{service.upper()}_BACKEND); known: {', '.join(registry)}")
    module, _, attr = registry[name].partition(":")
    target = getattr(importlib.import_module(module), attr)
    factory = getattr(target, "from_settings", None)
    if factory is not None:
        return factory(settings)
    return target() if isinstance(target, type) else target(settings)


def image_mismatch(trained_image: tuple[int, int], spec: Any, what: str = "takes") -> list[str]:
    """[] when the checkpoint's H, W are the spec's camera size, else the one line naming both."""
    if tuple(trained_image) == tuple(spec.image_shape):
        return []
    h, w = trained_image
    return [f"image: the checkpoint {what} {h}x{w} frames, the spec's camera is {spec.camera.height}x{spec.camera.width}"]


def checkpoint_mismatches(folder: Path, spec: Any, trained_for: Callable[[Path], dict],
                          mismatches: Callable[[dict, Any], list[str]], config_file: str = "config.json") -> list[str]:
    """Where `spec` does not fit the checkpoint in `folder` (what `trained_for` reads from it, compared by
    `mismatches`), each prefixed with the folder; a missing config is reported, not raised."""
    if not (Path(folder) / config_file).exists():
        return [f"no {config_file} in {folder}"]
    return [f"{folder}: {m}" for m in mismatches(trained_for(folder), spec)]
