"""DepthServing: DepthRequest -> DepthResponse on top of a backend (testable without HTTP)."""

from __future__ import annotations

import numpy as np

from shared.constants import IMAGE_SIZE
from shared.contracts import DepthRequest, DepthResponse, InstanceDepth
from shared.service import BadInput, check_batch
from shared.settings import get_settings
from shared.tensors import encode_array, expect_shape

from services.depth.backends.base import DepthBackend


def instance_depths(depth: np.ndarray, id_map: np.ndarray) -> list[InstanceDepth]:
    """depth: H,W float32, id_map: H,W int32 -> the median depth of every id > 0, ascending ids."""
    ids = id_map.ravel()
    values = depth.ravel()
    keep = ids > 0
    ids, values = ids[keep], values[keep]
    order = np.lexsort((values, ids))  # by id, then by depth inside each id
    ids, values = ids[order], values[order]
    uniq, start, count = np.unique(ids, return_index=True, return_counts=True)
    lo = values[start + (count - 1) // 2]
    hi = values[start + count // 2]
    return [InstanceDepth(id=int(i), depth=float((a + b) / 2)) for i, a, b in zip(uniq, lo, hi)]


class DepthServing:
    def __init__(self, backend: DepthBackend, max_images: int | None = None):
        self.backend = backend
        self.max_images = get_settings().max_batch_images if max_images is None else max_images

    def estimate(self, request: DepthRequest) -> DepthResponse:
        check_batch(request.images, "images", 1, self.max_images)
        images = expect_shape(request.images.to_numpy("images"), "images", (None, IMAGE_SIZE, IMAGE_SIZE, 3), "uint8")
        if len(images) == 0:
            raise BadInput("images", "needs at least one image")
        id_maps = None
        if request.id_maps is not None:
            id_maps = expect_shape(request.id_maps.to_numpy("id_maps"), "id_maps", images.shape[:3], "int32")
        depth = self.backend.estimate(images)
        expect_shape(depth, "depth", images.shape[:3], "float32")  # a backend bug is a 500, not silent
        per_instance = None
        if id_maps is not None:
            per_instance = [instance_depths(d, m) for d, m in zip(depth, id_maps)]
        return DepthResponse(depth=encode_array(depth), instance_depth=per_instance, backend=self.backend.name)
