"""World-model backends by name (`settings.world_model_backend`)."""

from __future__ import annotations

from shared.settings import Settings

KNOWN_BACKENDS = ("embedded",)


def load_backend(settings: Settings):
    if settings.world_model_backend == "embedded":
        from services.world_model.backends.embedded import EmbeddedWorldModel

        return EmbeddedWorldModel(settings.world_model_checkpoint, torch_threads=settings.torch_threads)
    raise ValueError(f"unknown world_model backend {settings.world_model_backend!r}; known: {', '.join(KNOWN_BACKENDS)}")
