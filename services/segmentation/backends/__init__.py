"""Segmentation backends by name (`settings.segmentation_backend`)."""

from __future__ import annotations

from shared.settings import Settings

KNOWN_BACKENDS = ("opencv",)


def load_backend(settings: Settings):
    if settings.segmentation_backend == "opencv":
        from services.segmentation.backends.opencv import OpenCVSegmentation

        return OpenCVSegmentation()
    raise ValueError(f"unknown segmentation backend {settings.segmentation_backend!r}; known: {', '.join(KNOWN_BACKENDS)}")
