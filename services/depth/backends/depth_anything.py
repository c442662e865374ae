"""Depth Anything (V2) through transformers, from a local model folder.

The relative models output affine-invariant inverse depth (disparity: larger is nearer, unknown
scale and shift). Our contract is depth, larger is farther, compared against metre tolerances by
the verifier, so `disparity_to_depth` maps each frame's robust disparity range (its DISP_LOW..
DISP_HIGH percentiles) linearly onto inverse depth between 1/far_m and 1/near_m (settings
depth_far_m, depth_near_m: the nearest and farthest scene points of the fixed camera) and inverts:

    d = clip((disp - p_low) / (p_high - p_low), 0, 1);  depth = 1 / (1/far_m + d * (1/near_m - 1/far_m))

This keeps the order (nearer stays nearer), is exact when the scene spans near_m..far_m and the
model is right up to scale and shift, and spends resolution where DINO-style disparity has it (near).
Metric fine-tunes (settings.depth_anything_metric) output metres already and are used as they are.
The prediction is resized (bicubic) to the input frame; per-instance medians are the service's
(services/depth/serving.instance_depths), as for the embedded backend. Model and processor are
injectable: anything with the transformers call conventions (`processor(images=..., return_tensors=
"pt")["pixel_values"]`, `model(pixel_values=...).predicted_depth: N,h,w`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.depth.backends.base import DepthBackend

DISP_LOW, DISP_HIGH = 2.0, 98.0   # percentiles of a frame's disparity mapped to far_m and near_m


def disparity_to_depth(disparity: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """disparity: N,H,W float (larger = nearer) -> depth: N,H,W float32 in [near_m, far_m] (larger = farther)."""
    if not 0 < near_m < far_m:
        raise ValueError(f"need 0 < near_m < far_m, got {near_m}, {far_m}")
    out = np.empty(disparity.shape, np.float32)
    for i, disp in enumerate(disparity.astype(np.float64)):
        lo, hi = np.percentile(disp, [DISP_LOW, DISP_HIGH])
        d = np.clip((disp - lo) / (hi - lo), 0, 1) if hi - lo > 1e-9 else np.full(disp.shape, 0.5)
        out[i] = 1.0 / (1.0 / far_m + d * (1.0 / near_m - 1.0 / far_m))
    return out


class DepthAnythingDepth(DepthBackend):
    name = "depth_anything"

    def __init__(self, model, processor, device: str = "cpu", metric: bool = False, near_m: float = 0.8,
                 far_m: float = 1.6, model_name: str = "depth_anything"):
        import torch

        if not metric and not 0 < near_m < far_m:
            raise ValueError(f"need 0 < depth_near_m < depth_far_m, got {near_m}, {far_m}")
        self._torch = torch
        self.net = model
        self.processor = processor
        self.device = torch.device(device)
        self.metric = metric
        self.near_m, self.far_m = near_m, far_m
        self._model = model_name

    @property
    def model(self) -> str:
        return self._model

    @classmethod
    def from_settings(cls, settings) -> "DepthAnythingDepth":
        folder = settings.depth_anything_path
        if folder is None or not Path(folder).is_dir():
            raise FileNotFoundError(f"set REOI_DEPTH_ANYTHING_PATH to a local Depth Anything model folder (got {folder})")
        import torch
        from transformers import AutoImageProcessor, AutoModelForDepthEstimation

        torch.set_num_threads(settings.torch_threads)
        processor = AutoImageProcessor.from_pretrained(str(folder), local_files_only=True)
        model = AutoModelForDepthEstimation.from_pretrained(str(folder), local_files_only=True)
        from shared.spec import spec_of

        depth = spec_of(settings).depth
        near_m, far_m = settings.depth_near_m or depth.near_m, settings.depth_far_m or depth.far_m
        return cls(model.to(settings.torch_device).eval(), processor, settings.torch_device, settings.depth_anything_metric,
                   near_m, far_m, model_name=f"depth_anything:{Path(folder).name}")

    def predict(self, images: np.ndarray) -> np.ndarray:
        """images: N,H,W,3 uint8 -> the model's raw output resized to H,W: N,H,W float32."""
        torch = self._torch
        h, w = images.shape[1:3]
        inputs = self.processor(images=list(images), return_tensors="pt")
        from services.torch_device import to_host, upload

        with torch.inference_mode():
            pixels = upload(np.asarray(inputs["pixel_values"]), self.device)                             # pinned, async
            raw = self.net(pixel_values=pixels).predicted_depth                                       # N,h',w'
            raw = torch.nn.functional.interpolate(raw[:, None].float(), size=(h, w), mode="bicubic", align_corners=False)
            return to_host({"depth": raw[:, 0]})["depth"].astype(np.float32, copy=False)

    def estimate(self, images: np.ndarray) -> np.ndarray:
        raw = self.predict(images)
        if self.metric:
            return np.maximum(raw, 0).astype(np.float32)
        return disparity_to_depth(raw, self.near_m, self.far_m)
