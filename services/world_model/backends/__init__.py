"""World-model backends by name (`settings.world_model_backend`)."""

from __future__ import annotations

from shared.settings import Settings

KNOWN_BACKENDS = ("embedded", "dino_wm")


def load_backend(settings: Settings):
    threads = settings.world_model_torch_threads or settings.torch_threads
    if settings.world_model_backend == "embedded":
        from services.world_model.backends.embedded import EmbeddedWorldModel

        return EmbeddedWorldModel(settings.world_model_checkpoint, torch_threads=threads,
                                  substep_m=settings.world_model_substep_m, device=settings.torch_device,
                                  decode_chunk=settings.world_model_decode_chunk)
    if settings.world_model_backend == "dino_wm":
        from services.world_model.backends.dino_wm import DinoWMWorldModel

        return DinoWMWorldModel.from_folder(
            settings.world_model_checkpoint, settings.world_model_trust_pickle, settings.world_model_dino_wm_src,
            epoch=settings.world_model_dino_wm_epoch, dinov2_path=settings.world_model_dinov2_path,
            dinov2_weights=settings.world_model_dinov2_weights, stats_file=settings.world_model_dino_wm_stats,
            device=settings.torch_device, threads=threads)
    raise ValueError(f"unknown world_model backend {settings.world_model_backend!r}; known: {', '.join(KNOWN_BACKENDS)}")
