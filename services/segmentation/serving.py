"""SegmentationServing: SegmentRequest -> SegmentResponse on a backend, with shape checks and overlays."""

from __future__ import annotations

from shared.contracts import SegmentRequest, SegmentResponse
from shared.service import BadInput, check_batch
from shared.settings import get_settings
from shared.spec import TaskSpec, spec_of
from shared.tensors import encode_ids, encode_png, expect_shape

from services.segmentation.backends.base import SegmentationBackend
from services.segmentation.overlay import render_overlay


class SegmentationServing:
    def __init__(self, backend: SegmentationBackend, spec: TaskSpec | None = None, max_images: int | None = None):
        self.backend = backend
        self.spec = spec or spec_of(get_settings())
        self.max_images = get_settings().max_batch_images if max_images is None else max_images

    def segment(self, request: SegmentRequest) -> SegmentResponse:
        check_batch(request.images, "images", 1, self.max_images)
        images = expect_shape(request.images.to_numpy("images"), "images", (None, *self.spec.image_shape, 3), "uint8")
        if len(images) == 0:
            raise BadInput("images", "empty batch")
        id_maps, instances = self.backend.segment(images, request.prompts)
        overlays = None
        if request.return_overlay:
            overlays = [encode_png(render_overlay(im, ids, inst)) for im, ids, inst in zip(images, id_maps, instances)]
        return SegmentResponse(id_maps=encode_ids(id_maps), instances=instances,
                               overlays=overlays, backend=self.backend.name)
