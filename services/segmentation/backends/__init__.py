"""Segmentation backends by name (`settings.segmentation_backend`): one registry, name -> "module:Class"."""

from __future__ import annotations

from shared.backends import load_registered
from shared.settings import Settings

from services.openmp import openmp_before_torch

BACKENDS = {
    "opencv": "services.segmentation.backends.opencv:OpenCVSegmentation",
    "sam2": "services.segmentation.backends.sam2:Sam2Segmentation",
}
KNOWN_BACKENDS = tuple(BACKENDS)


def load_backend(settings: Settings):
    openmp_before_torch(settings.torch_threads)  # before a learned backend imports torch (services.openmp)
    return load_registered("segmentation", BACKENDS, settings.segmentation_backend, settings)
