"""Inpainting backends by name (`settings.inpainting_backend`): one registry, name -> "module:attr"."""

from __future__ import annotations

from shared.backends import load_registered
from shared.settings import Settings

from services.openmp import openmp_before_torch

BACKENDS = {
    "opencv": "services.inpainting.backends.opencv:OpenCVInpainting",
    "learned": "services.inpainting.backends.learned:load_learned",   # LaMa or diffusers, by the model path
}
KNOWN_BACKENDS = tuple(BACKENDS)


def load_backend(settings: Settings):
    openmp_before_torch(settings.torch_threads)  # before a learned backend imports torch (services.openmp)
    return load_registered("inpainting", BACKENDS, settings.inpainting_backend, settings)
