"""InpaintingServing: InpaintRequest -> InpaintResponse on a backend, with the shape checks."""

from __future__ import annotations

from shared.constants import IMAGE_SIZE
from shared.contracts import InpaintRequest, InpaintResponse
from shared.service import BadInput, check_batch
from shared.settings import get_settings
from shared.tensors import encode_array, expect_shape

from services.inpainting.backends.base import InpaintingBackend


class InpaintingServing:
    def __init__(self, backend: InpaintingBackend, max_images: int | None = None):
        self.backend = backend
        self.max_images = get_settings().max_batch_images if max_images is None else max_images

    def inpaint(self, request: InpaintRequest) -> InpaintResponse:
        check_batch(request.images, "images", 1, self.max_images)
        images = expect_shape(request.images.to_numpy("images"), "images", (None, IMAGE_SIZE, IMAGE_SIZE, 3), "uint8")
        masks = expect_shape(request.masks.to_numpy("masks"), "masks", (None, IMAGE_SIZE, IMAGE_SIZE), "uint8")
        if len(masks) != len(images):
            raise BadInput("masks", f"got {len(masks)} masks for {len(images)} images")
        if len(images) == 0:
            raise BadInput("images", "empty batch")
        return InpaintResponse(images=encode_array(self.backend.inpaint(images, masks)), backend=self.backend.name)
