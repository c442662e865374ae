"""`load_backend(settings)`: the verifier backend named by `settings.verifier_backend` (one registry)."""

from __future__ import annotations

from services.verifier.backends.base import Judgement, VerifierBackend
from shared.backends import load_registered
from shared.settings import Settings

BACKENDS = {
    "geometric": "services.verifier.backends.geometric:GeometricBackend",
    "openai": "services.verifier.backends.openai_vlm:OpenAIVLMBackend",
}
KNOWN_BACKENDS = tuple(BACKENDS)


def load_backend(settings: Settings) -> VerifierBackend:
    return load_registered("verifier", BACKENDS, settings.verifier_backend, settings)


__all__ = ["BACKENDS", "KNOWN_BACKENDS", "Judgement", "VerifierBackend", "load_backend"]
