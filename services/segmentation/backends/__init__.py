"""Segmentation backends by name (`settings.segmentation_backend`)."""

from __future__ import annotations

from shared.settings import Settings

KNOWN_BACKENDS = ("opencv", "sam2")


def load_backend(settings: Settings):
    if settings.segmentation_backend == "opencv":
        from services.segmentation.backends.opencv import OpenCVSegmentation

        return OpenCVSegmentation()
    if settings.segmentation_backend == "sam2":
        from services.segmentation.backends.sam2 import Sam2Segmentation

        return Sam2Segmentation.from_settings(settings)
    raise ValueError(f"unknown segmentation backend {settings.segmentation_backend!r}; known: {', '.join(KNOWN_BACKENDS)}")
