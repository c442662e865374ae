"""Inpainting service: HTTP layer over a fake backend, input errors, the OpenCV backend."""

from __future__ import annotations

import numpy as np

from services.inpainting.app import create_app
from services.inpainting.backends.base import InpaintingBackend
from services.inpainting.backends.opencv import OpenCVInpainting
from shared.constants import IMAGE_SIZE
from shared.contracts import InpaintResponse

from tests.services.conftest import check_readiness_waits_for_backend, client_with_backend, error_fields, frames, tensor_json


class FakeInpainting(InpaintingBackend):
    name = "fake"

    def inpaint(self, images, masks):
        out = images.copy()
        out[masks != 0] = 0
        return out


def _body(n: int = 2) -> dict:
    masks = np.zeros((n, IMAGE_SIZE, IMAGE_SIZE), np.uint8)
    masks[:, 10:20, 10:20] = 1
    return {"images": tensor_json(frames(n)), "masks": tensor_json(masks)}


def test_inpaint_roundtrip_through_http():
    with client_with_backend(create_app, FakeInpainting()) as client:
        response = client.post("/v1/inpaint", json=_body(3))
    assert response.status_code == 200, response.text
    body = InpaintResponse.model_validate(response.json())
    images = body.images.to_numpy()
    assert body.backend == "fake" and images.shape == (3, IMAGE_SIZE, IMAGE_SIZE, 3)
    assert (images[:, 10:20, 10:20] == 0).all()


def test_bad_inputs_name_the_field():
    with client_with_backend(create_app, FakeInpainting(), max_body_mb=0.2) as client:
        body = _body()
        body["masks"] = tensor_json(np.zeros((2, IMAGE_SIZE, IMAGE_SIZE), np.int32))
        assert error_fields(client.post("/v1/inpaint", json=body)) == ["masks"]
        body = _body()
        body["masks"] = tensor_json(np.zeros((3, IMAGE_SIZE, IMAGE_SIZE), np.uint8))
        assert error_fields(client.post("/v1/inpaint", json=body)) == ["masks"]
        body = _body()
        body["images"]["data"] = "not base64!"
        response = client.post("/v1/inpaint", json=body)
        assert response.status_code == 422 and error_fields(response) == ["images"]
        big = {"images": tensor_json(frames(16)), "masks": tensor_json(np.zeros((16, IMAGE_SIZE, IMAGE_SIZE), np.uint8))}
        assert client.post("/v1/inpaint", json=big).status_code == 413


def test_readiness_waits_for_the_backend():
    check_readiness_waits_for_backend(create_app, "inpainting", FakeInpainting(),
                                      lambda client: client.post("/v1/inpaint", json=_body(1)))


def test_opencv_fills_the_dilated_mask_from_its_surroundings():
    image = np.full((1, IMAGE_SIZE, IMAGE_SIZE, 3), (200, 198, 190), np.uint8)
    image[0, 20:30, 20:30] = (20, 160, 40)                       # a green object on a grey table
    mask = np.zeros((1, IMAGE_SIZE, IMAGE_SIZE), np.uint8)
    mask[0, 21:29, 21:29] = 1                                    # a mask that misses the object's rim
    out = OpenCVInpainting().inpaint(image, mask)
    assert np.abs(out[0, 18:32, 18:32].astype(int) - (200, 198, 190)).max() <= 12
    assert (out[0, :10] == image[0, :10]).all()                  # far from the mask: untouched
    assert (OpenCVInpainting().inpaint(image, np.zeros_like(mask)) == image).all()
