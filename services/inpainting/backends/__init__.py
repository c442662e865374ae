"""Inpainting backends by name (`settings.inpainting_backend`)."""

from __future__ import annotations

from shared.settings import Settings

KNOWN_BACKENDS = ("opencv", "learned")


def load_backend(settings: Settings):
    if settings.inpainting_backend == "opencv":
        from services.inpainting.backends.opencv import OpenCVInpainting

        return OpenCVInpainting()
    if settings.inpainting_backend == "learned":
        from services.inpainting.backends.learned import load_learned

        return load_learned(settings)
    raise ValueError(f"unknown inpainting backend {settings.inpainting_backend!r}; known: {', '.join(KNOWN_BACKENDS)}")
