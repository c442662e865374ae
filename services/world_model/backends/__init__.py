"""World-model backends by name (`settings.world_model_backend`): one registry, name -> "module:Class"."""

from __future__ import annotations

from shared.backends import load_registered
from shared.settings import Settings

from services.openmp import openmp_before_torch

BACKENDS = {
    "embedded": "services.world_model.backends.embedded:EmbeddedWorldModel",
    "dino_wm": "services.world_model.backends.dino_wm:DinoWMWorldModel",
}
KNOWN_BACKENDS = tuple(BACKENDS)


def load_backend(settings: Settings):
    # before torch is imported: its threads must not spin on shared cores, and every thread gets the process's count
    openmp_before_torch(settings.world_model_torch_threads or settings.torch_threads)
    return load_registered("world_model", BACKENDS, settings.world_model_backend, settings)


def spec_mismatches(settings: Settings, spec) -> list[str]:
    """Before loading: where the configured checkpoint does not fit `spec` (embedded only; cheap, no torch)."""
    if settings.world_model_backend != "embedded":
        return []
    from services.world_model.fit import checkpoint_mismatches

    return checkpoint_mismatches(settings.world_model_checkpoint, spec)
