"""Learned inpainting: a LaMa TorchScript file or a diffusers inpainting pipeline, from a local path.

`load_learned(settings)` picks by what `settings.inpainting_model_path` is:
  a file (big-lama.pt and the like)   LamaInpainting: `model(image, mask) -> image`, all B,C,H,W
                                      float32 in [0, 1] (image C=3 RGB, mask C=1 with 1 = fill),
                                      H,W padded (reflect) to a multiple of 8, cropped back after.
  a folder with model_index.json      DiffusersInpainting: AutoPipelineForInpainting, local files
                                      only, `settings.inpainting_prompt`, PIL image + L mask (white
                                      = fill), float16 on CUDA.
Both work the same way around the model: the mask is dilated by the embedded backend's DILATE_PX
(the same soft-rim reasoning, services/inpainting/backends/opencv.py), frames and masks are
resized to the work size (LaMa 256, diffusers 512: the resolutions they were trained at; bicubic
for frames; a mask covers every work pixel touching it), filled, resized back (area), and only the dilated mask's pixels
are taken from the fill: every other pixel is the input's, exactly. The model objects are
injectable (`LamaInpainting(model)`, `DiffusersInpainting(pipe)`) so tests use fakes.
"""

from __future__ import annotations

import abc
import warnings
from pathlib import Path

import cv2
import numpy as np

from services.inpainting.backends.base import InpaintingBackend
from services.inpainting.backends.opencv import DILATE_PX, OpenCVInpainting

PAD_MULTIPLE = 8            # LaMa's downsampling needs sides divisible by 8
LAMA_WORK_SIZE = 256
DIFFUSERS_WORK_SIZE = 512
DIFFUSERS_STEPS = 20


class LearnedInpainting(InpaintingBackend, abc.ABC):
    name = "learned"

    def __init__(self, work_size: int, dilate_px: int = DILATE_PX, model_name: str = "learned"):
        self.work_size = work_size
        self._dilate = OpenCVInpainting(dilate_px=dilate_px)
        self._model = model_name

    @property
    def model(self) -> str:
        return self._model

    @abc.abstractmethod
    def fill(self, images: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """images: M,S,S,3 uint8, masks: M,S,S bool (S = work_size) -> M,S,S,3 uint8 filled."""

    def inpaint(self, images: np.ndarray, masks: np.ndarray) -> np.ndarray:
        out = images.copy()
        todo = [i for i in range(len(images)) if masks[i].any()]
        if not todo:
            return out
        h, w = images.shape[1:3]
        size = (self.work_size, self.work_size)
        grown = {i: self._dilate.dilated(masks[i]) > 0 for i in todo}
        work_images = np.stack([cv2.resize(images[i], size, interpolation=cv2.INTER_CUBIC) for i in todo])
        # bilinear > 0: every work pixel touching a masked pixel fills, so the area resize back never
        # mixes the unfilled distractor into a masked pixel
        work_masks = np.stack([cv2.resize(grown[i].astype(np.float32), size, interpolation=cv2.INTER_LINEAR) > 0 for i in todo])
        filled = self.fill(work_images, work_masks)
        for k, i in enumerate(todo):
            back = cv2.resize(filled[k], (w, h), interpolation=cv2.INTER_AREA)
            out[i][grown[i]] = back[grown[i]]
        return out


class LamaInpainting(LearnedInpainting):
    def __init__(self, model, device: str = "cpu", work_size: int = LAMA_WORK_SIZE, dilate_px: int = DILATE_PX,
                 model_name: str = "lama"):
        import torch

        super().__init__(work_size, dilate_px, model_name)
        self._torch = torch
        self.net = model
        self.device = torch.device(device)

    @classmethod
    def from_file(cls, path: Path, device: str = "cpu", work_size: int | None = None) -> "LamaInpainting":
        import torch

        with warnings.catch_warnings():          # torch 2.13 deprecates TorchScript; big-lama ships as one
            warnings.simplefilter("ignore", DeprecationWarning)
            model = torch.jit.load(str(path), map_location=device).eval()   # TorchScript: no pickle
        return cls(model, device, work_size or LAMA_WORK_SIZE, model_name=f"lama:{Path(path).name}")

    def fill(self, images: np.ndarray, masks: np.ndarray) -> np.ndarray:
        torch = self._torch
        h, w = images.shape[1:3]
        pad_h, pad_w = -h % PAD_MULTIPLE, -w % PAD_MULTIPLE
        x = torch.from_numpy(np.array(images)).to(self.device).permute(0, 3, 1, 2).float() / 255    # M,3,H,W
        m = torch.from_numpy(masks.astype(np.float32)).to(self.device)[:, None]                 # M,1,H,W
        if pad_h or pad_w:
            x = torch.nn.functional.pad(x, (0, pad_w, 0, pad_h), mode="reflect")
            m = torch.nn.functional.pad(m, (0, pad_w, 0, pad_h), mode="reflect")
        with torch.inference_mode():
            y = self.net(x, m)[:, :, :h, :w]
        return (y.float().clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1).cpu().numpy()


class DiffusersInpainting(LearnedInpainting):
    def __init__(self, pipe, prompt: str = "", work_size: int = DIFFUSERS_WORK_SIZE, dilate_px: int = DILATE_PX,
                 steps: int = DIFFUSERS_STEPS, model_name: str = "diffusers"):
        super().__init__(work_size, dilate_px, model_name)
        self.pipe = pipe
        self.prompt = prompt
        self.steps = steps

    @classmethod
    def from_folder(cls, folder: Path, device: str = "cpu", prompt: str = "",
                    work_size: int | None = None) -> "DiffusersInpainting":
        import torch
        from diffusers import AutoPipelineForInpainting

        dtype = torch.float16 if device.startswith("cuda") else torch.float32
        pipe = AutoPipelineForInpainting.from_pretrained(str(folder), local_files_only=True, torch_dtype=dtype).to(device)
        pipe.set_progress_bar_config(disable=True)
        return cls(pipe, prompt, work_size or DIFFUSERS_WORK_SIZE, model_name=f"diffusers:{Path(folder).name}")

    def fill(self, images: np.ndarray, masks: np.ndarray) -> np.ndarray:
        from PIL import Image

        out = []
        for image, mask in zip(images, masks):
            result = self.pipe(prompt=self.prompt, image=Image.fromarray(image), mask_image=Image.fromarray(mask.astype(np.uint8) * 255),
                               height=self.work_size, width=self.work_size, num_inference_steps=self.steps).images[0]
            out.append(np.asarray(result.convert("RGB").resize((self.work_size, self.work_size)), np.uint8))
        return np.stack(out)


def load_learned(settings) -> LearnedInpainting:
    path = settings.inpainting_model_path
    if path is None or not Path(path).exists():
        raise FileNotFoundError(f"set REOI_INPAINTING_MODEL_PATH to a LaMa TorchScript file or a diffusers folder (got {path})")
    path = Path(path)
    if path.is_file():
        return LamaInpainting.from_file(path, settings.torch_device, settings.inpainting_work_size)
    if (path / "model_index.json").exists():
        return DiffusersInpainting.from_folder(path, settings.torch_device, settings.inpainting_prompt, settings.inpainting_work_size)
    raise ValueError(f"{path}: neither a TorchScript file nor a diffusers pipeline folder (no model_index.json)")
