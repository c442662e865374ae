"""`load_backend(settings)`: the verifier backend named by `settings.verifier_backend`."""

from __future__ import annotations

from services.verifier.backends.base import Judgement, VerifierBackend
from shared.settings import Settings

KNOWN_BACKENDS = ("geometric", "openai")


def load_backend(settings: Settings) -> VerifierBackend:
    name = settings.verifier_backend
    if name == "geometric":
        from services.verifier.backends.geometric import GeometricBackend

        return GeometricBackend()
    if name == "openai":
        from services.verifier.backends.openai_vlm import OpenAIVLMBackend

        return OpenAIVLMBackend.from_settings(settings)
    raise ValueError(f"unknown verifier_backend {name!r}; known: {', '.join(KNOWN_BACKENDS)}")


__all__ = ["KNOWN_BACKENDS", "Judgement", "VerifierBackend", "load_backend"]
