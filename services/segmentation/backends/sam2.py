"""The SAM 2 backend: automatic masks, or Grounded-SAM2 (detector boxes -> SAM 2 masks) with prompts.

Two modes, per frame:
  prompted   with a detector (Grounding DINO from a local transformers folder): the request's
             prompts, else settings.segmentation_prompts, give boxes and phrases; SAM 2's image
             predictor turns every box into one mask (multimask_output=False). Score = the
             detector's box score; label from the phrase (sam2_masks: keywords or "label: phrase").
  automatic  without a detector: SAM 2's automatic mask generator; every mask is an "object"
             scored by its predicted IoU (prompts are ignored, as the interface allows).
Masks become the id map and instances by sam2_masks.to_contract (overlaps, numbering); the
service draws the overlay from them. The model objects are injectable: `Sam2Segmentation(
mask_generator=..., predictor=..., detector=...)` takes anything with SAM 2's `generate(image)`,
`set_image(image)` / `predict(box=..., multimask_output=False)` and a `detect(image, phrases)`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.contracts import Instance

from services.segmentation.backends.base import SegmentationBackend
from services.segmentation.backends.sam2_masks import MAX_AUTO_FRACTION, Candidate, label_of, parse_prompts, to_contract


class Sam2Segmentation(SegmentationBackend):
    name = "sam2"

    def __init__(self, mask_generator=None, predictor=None, detector=None, default_prompts: str = "",
                 model_name: str = "sam2"):
        if detector is not None and predictor is None:
            raise ValueError("a detector needs the SAM 2 image predictor to turn its boxes into masks")
        if detector is None and mask_generator is None:
            raise ValueError("need SAM 2's automatic mask generator, or a detector and the image predictor")
        self.mask_generator = mask_generator
        self.predictor = predictor
        self.detector = detector
        self.default_prompts = [default_prompts] if default_prompts else []
        self._model = model_name

    @property
    def model(self) -> str:
        return self._model

    @classmethod
    def from_settings(cls, settings) -> "Sam2Segmentation":
        ckpt = settings.segmentation_sam2_checkpoint
        if ckpt is None or not Path(ckpt).exists():
            raise FileNotFoundError(f"set REOI_SEGMENTATION_SAM2_CHECKPOINT to a local SAM 2 .pt file (got {ckpt})")
        import torch
        from sam2.automatic_mask_generator import SAM2AutomaticMaskGenerator
        from sam2.build_sam import build_sam2
        from sam2.sam2_image_predictor import SAM2ImagePredictor

        torch.set_num_threads(settings.torch_threads)
        sam = build_sam2(_config_name(settings.segmentation_sam2_config), str(ckpt), device=settings.torch_device)
        detector, predictor, generator = None, None, None
        if settings.segmentation_detector_path is not None:
            from services.segmentation.backends.grounding_dino import GroundingDinoDetector

            detector = GroundingDinoDetector.from_folder(
                settings.segmentation_detector_path, settings.segmentation_box_threshold,
                settings.segmentation_text_threshold, device=settings.torch_device)
            predictor = SAM2ImagePredictor(sam)
            name = f"grounded-sam2:{Path(ckpt).name}+{Path(settings.segmentation_detector_path).name}"
        else:
            generator = SAM2AutomaticMaskGenerator(sam)
            name = f"sam2-auto:{Path(ckpt).name}"
        from shared.spec import spec_of

        prompts = settings.segmentation_prompts or spec_of(settings).prompt_text
        return cls(generator, predictor, detector, prompts, name)

    def segment(self, images: np.ndarray, prompts: list[str] | None = None) -> tuple[np.ndarray, list[list[Instance]]]:
        id_maps = np.zeros(images.shape[:3], np.int32)
        instances = []
        for i, image in enumerate(images):
            image = np.ascontiguousarray(image)
            if self.detector is not None:
                candidates = self.prompted(image, prompts or self.default_prompts)
            else:
                candidates = self.automatic(image)
            id_maps[i], found = to_contract(candidates, image.shape[:2])
            instances.append(found)
        return id_maps, instances

    def prompted(self, image: np.ndarray, prompts: list[str]) -> list[Candidate]:
        """image: H,W,3 uint8 -> one candidate per detected box, its mask from SAM 2."""
        phrases, explicit = parse_prompts(prompts)
        detections = self.detector.detect(image, phrases)
        if not detections:
            return []
        self.predictor.set_image(image)
        boxes = np.array([d.box for d in detections], np.float32)                   # N,4 xyxy
        masks, _, _ = self.predictor.predict(box=boxes, multimask_output=False)
        masks = np.asarray(masks).reshape(len(detections), *image.shape[:2]) > 0.5  # N,H,W
        return [Candidate(m, d.score, label_of(d.phrase, explicit), d.phrase or "object")
                for m, d in zip(masks, detections)]

    def automatic(self, image: np.ndarray) -> list[Candidate]:
        """image: H,W,3 uint8 -> every automatic mask below MAX_AUTO_FRACTION of the frame, as an object."""
        limit = MAX_AUTO_FRACTION * image.shape[0] * image.shape[1]
        out = []
        for record in self.mask_generator.generate(image):
            mask = np.asarray(record["segmentation"], bool)
            if mask.sum() <= limit:
                out.append(Candidate(mask, float(record.get("predicted_iou", 1.0)), "object", "object"))
        return out


def _config_name(config: str) -> str:
    """A config name inside the sam2 package as is; a .yaml file elsewhere: its folder becomes
    hydra's config dir (sam2 composes its configs with hydra) and its name is returned."""
    path = Path(config)
    if not path.is_absolute() or not path.exists():
        return config
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    initialize_config_dir(config_dir=str(path.parent), version_base="1.2")
    return path.name
