"""DepthServing: DepthRequest -> DepthResponse on top of a backend (testable without HTTP).

With a batcher (depth_batcher: the service's), the images of concurrent requests go through the backend in
one forward pass (dynamic batching), each request getting its own rows back.
"""

from __future__ import annotations

import numpy as np
from fastapi import HTTPException

from shared import deadlines
from shared.batching import ROW_STABLE_IMAGES, Alone, Batcher, default_max_wait_ms
from shared.contracts import DepthRequest, DepthResponse, InstanceDepth
from shared.service import BadInput, check_batch
from shared.settings import Settings, get_settings
from shared.spec import TaskSpec, spec_of
from shared.tensors import encode_array, expect_ids, expect_shape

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


DepthItem = tuple[DepthBackend, np.ndarray]  # backend, images N,H,W,3 uint8


def estimate_together(items: list[DepthItem]) -> list[np.ndarray]:
    """Requests of one backend -> each one's depth N_i,H,W float32, from one forward pass over all images."""
    backend = items[0][0]
    if len(items) == 1:
        return [backend.estimate(items[0][1])]
    depth = backend.estimate(np.concatenate([images for _, images in items]))
    bounds = np.cumsum([len(images) for _, images in items])[:-1]
    return np.split(depth, bounds)


# Requests of fewer images run alone: the embedded network's depth comes out bit for bit the same in any forward
# pass of 16 or more images, while smaller passes differ in the last float bits, so a merge could move a verdict.
MERGE_FLOOR_IMAGES = ROW_STABLE_IMAGES


def _batch_key(item: DepthItem):
    backend, images = item
    return (id(backend), images.shape[1:]) if len(images) >= MERGE_FLOOR_IMAGES else Alone(id(item))


def depth_batcher(settings: Settings) -> Batcher[DepthItem, np.ndarray]:
    """Merges concurrent requests (same backend and image size, MERGE_FLOOR_IMAGES or more each) up to
    depth_max_batch images, waiting at most depth_max_wait_ms for company (unset: 0 on the CPU, 2 ms on a card)."""
    wait_ms = default_max_wait_ms(settings.depth_max_wait_ms, settings.torch_device)
    return Batcher(estimate_together, max_size=settings.depth_max_batch, max_wait_ms=wait_ms,
                   size=lambda item: len(item[1]), key=_batch_key, name="depth")


class DepthServing:
    def __init__(self, backend: DepthBackend, spec: TaskSpec | None = None, max_images: int | None = None,
                 batcher: Batcher[DepthItem, np.ndarray] | None = None):
        """batcher: shares the backend with concurrent requests (depth_batcher); None: calls it directly."""
        self.backend = backend
        self.spec = spec or spec_of(get_settings())
        self.max_images = get_settings().max_batch_images if max_images is None else max_images
        self.batcher = batcher

    def _estimate(self, images: np.ndarray) -> np.ndarray:
        if self.batcher is None:
            return self.backend.estimate(images)
        try:
            return self.batcher.submit((self.backend, images))
        except deadlines.DeadlinePassed as exc:  # dropped from its batch: nobody waits for the answer any more
            raise HTTPException(status_code=503, detail=str(exc)) from None

    def estimate(self, request: DepthRequest) -> DepthResponse:
        check_batch(request.images, "images", 1, self.max_images)
        images = expect_shape(request.images.to_numpy("images"), "images", (None, *self.spec.image_shape, 3), "uint8")
        if len(images) == 0:
            raise BadInput("images", "needs at least one image")
        id_maps = None
        if request.id_maps is not None:
            id_maps = expect_ids(request.id_maps.to_numpy("id_maps"), "id_maps", images.shape[:3])
        depth = self._estimate(images)
        expect_shape(depth, "depth", images.shape[:3], "float32")  # a backend bug is a 500, not silent
        per_instance = None
        if id_maps is not None:
            per_instance = [instance_depths(d, m) for d, m in zip(depth, id_maps)]
        return DepthResponse(depth=encode_array(depth), instance_depth=per_instance, backend=self.backend.name)
