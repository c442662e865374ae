"""Grounding DINO (transformers) as a text-prompted box detector for the SAM 2 backend.

    detector = GroundingDinoDetector.from_folder("/models/grounding-dino-tiny", device="cuda")
    detector.detect(image, ["green pepper", "pan"])  # image: H,W,3 uint8 -> [Detection(box, score, phrase)]

The model and processor load from a local folder only (local_files_only=True); they can be any
objects with the transformers call conventions (tests inject fakes). Phrases are joined the way
Grounding DINO expects: lower case, each ending with '.'.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Detection:
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 in pixels of the input image
    score: float
    phrase: str


def prompt_text(phrases: list[str]) -> str:
    """["Green pepper", "pan."] -> "green pepper. pan." """
    return " ".join(p.strip().rstrip(".").lower() + "." for p in phrases if p.strip())


class GroundingDinoDetector:
    def __init__(self, model, processor, box_threshold: float = 0.3, text_threshold: float = 0.25, device: str = "cpu"):
        self.model = model
        self.processor = processor
        self.box_threshold = box_threshold
        self.text_threshold = text_threshold
        self.device = device
        params = inspect.signature(processor.post_process_grounded_object_detection).parameters
        self._box_kw = "threshold" if "threshold" in params else "box_threshold"   # renamed in transformers v5

    @classmethod
    def from_folder(cls, folder: Path, box_threshold: float = 0.3, text_threshold: float = 0.25,
                    device: str = "cpu") -> "GroundingDinoDetector":
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

        processor = AutoProcessor.from_pretrained(str(folder), local_files_only=True)
        model = AutoModelForZeroShotObjectDetection.from_pretrained(str(folder), local_files_only=True)
        return cls(model.to(device).eval(), processor, box_threshold, text_threshold, device)

    def detect(self, image: np.ndarray, phrases: list[str]) -> list[Detection]:
        """image: H,W,3 uint8 -> detections above the thresholds, boxes clipped to the image."""
        import torch
        from PIL import Image

        text = prompt_text(phrases)
        if not text:
            return []
        h, w = image.shape[:2]
        inputs = self.processor(images=Image.fromarray(image), text=text, return_tensors="pt").to(self.device)
        with torch.inference_mode():
            outputs = self.model(**inputs)
        result = self.processor.post_process_grounded_object_detection(
            outputs, inputs["input_ids"], target_sizes=[(h, w)], text_threshold=self.text_threshold,
            **{self._box_kw: self.box_threshold})[0]
        labels = result.get("text_labels", result.get("labels"))
        out = []
        for box, score, phrase in zip(result["boxes"].tolist(), result["scores"].tolist(), labels):
            x0, y0, x1, y1 = (float(np.clip(v, 0, lim)) for v, lim in zip(box, (w, h, w, h)))
            if x1 > x0 and y1 > y0:
                out.append(Detection((x0, y0, x1, y1), float(score), str(phrase)))
        return out
