"""`load_backend(settings)`: the depth backend named by `settings.depth_backend`."""

from __future__ import annotations

from shared.settings import Settings

from services.depth.backends.base import DepthBackend

KNOWN_BACKENDS = ("embedded", "depth_anything")


def load_backend(settings: Settings) -> DepthBackend:
    name = settings.depth_backend
    if name == "embedded":
        from services.depth.backends.embedded import EmbeddedDepth

        return EmbeddedDepth(settings.depth_checkpoint, threads=settings.torch_threads, device=settings.torch_device,
                             chunk=settings.depth_chunk_images)
    if name == "depth_anything":
        from services.depth.backends.depth_anything import DepthAnythingDepth

        return DepthAnythingDepth.from_settings(settings)
    raise ValueError(f"unknown depth backend {name!r}; known: {', '.join(KNOWN_BACKENDS)}")
