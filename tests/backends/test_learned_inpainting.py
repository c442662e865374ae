"""The learned inpainting adapters on fake models: [0,1] conventions, padding, dilation, compositing."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from shared.constants import IMAGE_SIZE
from shared.settings import Settings
from services.inpainting.backends import load_backend
from services.inpainting.backends.learned import DiffusersInpainting, LamaInpainting, load_learned
from services.inpainting.backends.opencv import OpenCVInpainting

torch = pytest.importorskip("torch")
S = IMAGE_SIZE


class FakeLama(torch.nn.Module):
    """image*(1-mask) + mask*0.5: fills with mid-grey; records what it was given."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def forward(self, image, mask):
        self.seen.append((image.clone(), mask.clone()))
        return image * (1 - mask) + 0.5 * mask


class GreyFill(torch.nn.Module):
    """A TorchScript-able LaMa stand-in (image, mask) -> image."""

    def forward(self, image: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return image * (1 - mask) + 0.5 * mask


def frames_and_masks():
    images = np.random.default_rng(0).integers(0, 256, (3, S, S, 3), dtype=np.uint8)
    masks = np.zeros((3, S, S), np.uint8)
    masks[0, 20:30, 20:30] = 1
    masks[2, 0:5, 60:64] = 255
    return images, masks


@pytest.mark.parametrize("work_size", [64, 100])
def test_lama_conventions_and_compositing(work_size):
    fake = FakeLama()
    backend = LamaInpainting(fake, work_size=work_size)
    images, masks = frames_and_masks()
    out = backend.inpaint(images, masks)
    (image, mask), = fake.seen                                   # one batched call, images with masks only
    padded = work_size + (-work_size % 8)
    assert image.shape == (2, 3, padded, padded) and mask.shape == (2, 1, padded, padded)
    assert 0.0 <= float(image.min()) and float(image.max()) <= 1.0 and set(mask.unique().tolist()) <= {0.0, 1.0}
    grown = OpenCVInpainting().dilated(masks[0]) > 0             # the embedded backend's dilation
    assert grown.sum() == 12 * 12
    assert (np.abs(out[0][grown].astype(int) - 128) <= 1).all()
    assert np.array_equal(out[0][~grown], images[0][~grown])     # outside the mask: the input, exactly
    assert np.array_equal(out[1], images[1])                     # no mask: untouched


def test_diffusers_adapter_on_a_fake_pipeline():
    from PIL import Image

    class Result:
        def __init__(self, images):
            self.images = images

    class FakePipe:
        def __init__(self):
            self.calls = []

        def __call__(self, prompt, image, mask_image, height, width, num_inference_steps):
            self.calls.append((prompt, image.size, mask_image.mode, height, num_inference_steps))
            assert np.asarray(mask_image).max() == 255
            return Result([Image.new("RGB", (width, height), (0, 0, 255))])

    pipe = FakePipe()
    backend = DiffusersInpainting(pipe, prompt="empty table", work_size=96, steps=3)
    images, masks = frames_and_masks()
    out = backend.inpaint(images, masks)
    assert pipe.calls == [("empty table", (96, 96), "L", 96, 3)] * 2
    grown = OpenCVInpainting().dilated(masks[2]) > 0
    assert (out[2][grown] == (0, 0, 255)).all() and np.array_equal(out[2][~grown], images[2][~grown])


def test_load_learned_picks_by_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="REOI_INPAINTING_MODEL_PATH"):
        load_backend(Settings(inpainting_backend="learned"))
    scripted = torch.jit.trace(GreyFill(), (torch.zeros(1, 3, 8, 8), torch.zeros(1, 1, 8, 8)))
    torch.jit.save(scripted, str(tmp_path / "big-lama.pt"))
    backend = load_backend(Settings(inpainting_backend="learned", inpainting_model_path=tmp_path / "big-lama.pt"))
    assert isinstance(backend, LamaInpainting) and backend.name == "learned" and backend.model == "lama:big-lama.pt"
    images, masks = frames_and_masks()
    assert backend.inpaint(images, masks).shape == images.shape
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="model_index.json"):
        load_learned(Settings(inpainting_model_path=tmp_path / "empty"))


@pytest.mark.skipif(not os.environ.get("REOI_TEST_LAMA_PATH"),
                    reason="REOI_TEST_LAMA_PATH (a LaMa TorchScript file or diffusers folder) is not set")
def test_real_learned_inpainting():
    backend = load_learned(Settings(inpainting_model_path=Path(os.environ["REOI_TEST_LAMA_PATH"])))
    images, masks = frames_and_masks()
    out = backend.inpaint(images, masks)
    grown = OpenCVInpainting().dilated(masks[0]) > 0
    assert out.shape == images.shape and np.array_equal(out[0][~grown], images[0][~grown])
