"""`load_backend(settings)`: the depth backend named by `settings.depth_backend` (one registry)."""

from __future__ import annotations

from shared.backends import load_registered
from shared.settings import Settings

from services.openmp import openmp_before_torch

from services.depth.backends.base import DepthBackend

BACKENDS = {
    "embedded": "services.depth.backends.embedded:EmbeddedDepth",
    "depth_anything": "services.depth.backends.depth_anything:DepthAnythingDepth",
    "plane": "services.depth.backends.plane:PlaneDepth",
}
KNOWN_BACKENDS = tuple(BACKENDS)


def load_backend(settings: Settings) -> DepthBackend:
    # before torch is imported: its threads must not spin on shared cores, and every thread gets the process's count
    openmp_before_torch(settings.torch_threads)
    return load_registered("depth", BACKENDS, settings.depth_backend, settings)


def spec_mismatches(settings: Settings, spec) -> list[str]:
    """Before loading: where the configured checkpoint does not fit `spec` (embedded only; cheap, no torch)."""
    if settings.depth_backend != "embedded":
        return []
    from services.depth.fit import checkpoint_mismatches

    return checkpoint_mismatches(settings.depth_checkpoint, spec)
