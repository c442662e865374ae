"""The SAM 2 backend's adapter logic on fake model objects: prompts, labels, overlaps, contract."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from shared.constants import IMAGE_SIZE
from shared.contracts import SegmentRequest
from shared.settings import Settings
from shared.tensors import encode_array
from services.segmentation.backends.grounding_dino import Detection, GroundingDinoDetector, prompt_text
from services.segmentation.backends.sam2 import Sam2Segmentation
from services.segmentation.backends.sam2_masks import Candidate, label_of, parse_prompts, to_contract
from services.segmentation.serving import SegmentationServing

S = IMAGE_SIZE


def box_mask(x0, y0, x1, y1) -> np.ndarray:
    m = np.zeros((S, S), bool)
    m[y0:y1, x0:x1] = True
    return m


class FakeDetector:
    """Returns fixed detections and records the phrases it was asked for."""

    def __init__(self, detections):
        self.detections, self.asked = detections, []

    def detect(self, image, phrases):
        self.asked.append(phrases)
        return self.detections


class FakePredictor:
    """SAM 2's image predictor: each box becomes its filled rectangle (N,1,H,W like multimask_output=False)."""

    def __init__(self):
        self.images = []

    def set_image(self, image):
        self.images.append(image.shape)

    def predict(self, box, multimask_output):
        assert multimask_output is False and box.shape[1] == 4
        masks = np.stack([box_mask(*np.round(b).astype(int))[None].astype(np.float32) for b in box])
        return masks, np.ones((len(box), 1)), None


class FakeGenerator:
    def __init__(self, records):
        self.records = records

    def generate(self, image):
        return self.records


def test_label_mapping():
    assert [label_of(p) for p in ("robot arm", "gripper", "green pepper", "pan", "cutting board", "stove", "table", "purple pot", "mug")] == \
        ["robot", "robot", "target", "goal", "support", "support", "background", "goal", "object"]
    assert label_of("panel") == "object"                          # whole words only
    phrases, explicit = parse_prompts(["target: red apple. pan", "goal:blue bowl."])
    assert phrases == ["red apple", "pan", "blue bowl"] and explicit == {"red apple": "target", "blue bowl": "goal"}
    assert label_of("apple", explicit) == "target" and label_of("blue bowl", explicit) == "goal"


def test_overlaps_smallest_wins_duplicates_dropped_ids_by_label():
    board = Candidate(box_mask(10, 10, 40, 40), 0.9, "support", "cutting board")
    pepper = Candidate(box_mask(20, 20, 26, 26), 0.5, "target", "green pepper")
    dup = Candidate(box_mask(10, 10, 40, 39), 0.6, "object", "object")        # IoU 0.97 with the board
    robot = Candidate(box_mask(0, 0, 8, 30), 0.7, "robot", "gripper")
    table = Candidate(box_mask(0, 0, S, S), 0.99, "background", "table")
    speck = Candidate(box_mask(60, 60, 61, 62), 0.9, "object", "object")       # 2 px < MIN_AREA
    id_map, inst = to_contract([board, pepper, dup, robot, table, speck], (S, S))
    assert [(i.id, i.label, i.name) for i in inst] == [(1, "robot", "gripper"), (2, "target", "green pepper"), (3, "support", "cutting board")]
    assert (id_map[20:26, 20:26] == 2).all() and id_map[12, 12] == 3 and id_map[63, 0] == 0
    assert inst[1].bbox == [20, 20, 26, 26] and inst[1].area == 36
    assert inst[2].area == 30 * 30 - 36 and id_map.dtype == np.int32
    assert set(np.unique(id_map)) == {0, 1, 2, 3}


def test_grounded_mode_uses_prompts_or_defaults():
    detector = FakeDetector([Detection((4, 4, 20, 20), 0.8, "green pepper"), Detection((30, 30, 50, 50), 0.6, "mug"),
                             Detection((0, 40, 64, 64), 0.9, "table")])
    backend = Sam2Segmentation(predictor=FakePredictor(), detector=detector, default_prompts="robot arm. pan.")
    images = np.zeros((2, S, S, 3), np.uint8)
    id_maps, instances = backend.segment(images, None)
    assert detector.asked[0] == ["robot arm", "pan"]
    assert id_maps.shape == (2, S, S) and [i.label for i in instances[0]] == ["target", "object"]
    assert instances[0][0].score == pytest.approx(0.8) and instances[0][1].bbox == [30, 30, 50, 50]  # the table is background
    backend.segment(images[:1], ["target: mug"])
    assert detector.asked[-1] == ["mug"]


def test_automatic_mode_drops_background_sized_masks():
    records = [{"segmentation": box_mask(0, 0, S, S), "predicted_iou": 0.99, "area": S * S},
               {"segmentation": box_mask(5, 5, 15, 15), "predicted_iou": 1.3, "area": 100}]
    backend = Sam2Segmentation(mask_generator=FakeGenerator(records))
    id_maps, instances = backend.segment(np.zeros((1, S, S, 3), np.uint8), ["ignored"])
    assert [(i.label, i.name, i.score, i.area) for i in instances[0]] == [("object", "object", 1.0, 100)]


def test_serving_with_overlay():
    backend = Sam2Segmentation(predictor=FakePredictor(), detector=FakeDetector([Detection((4, 4, 20, 20), 0.8, "pan")]))
    request = SegmentRequest(images=encode_array(np.zeros((1, S, S, 3), np.uint8)), return_overlay=True)
    response = SegmentationServing(backend).segment(request)
    assert response.backend == "sam2" and response.instances[0][0].label == "goal" and len(response.overlays) == 1


def test_needs_a_model():
    with pytest.raises(ValueError):
        Sam2Segmentation()
    with pytest.raises(ValueError):
        Sam2Segmentation(detector=FakeDetector([]))


def test_importing_the_backends_stays_light():
    import services.segmentation.backends  # noqa: F401
    import services.segmentation.backends.sam2  # noqa: F401

    assert "sam2" not in sys.modules and "transformers" not in sys.modules


def test_grounding_dino_glue_on_fakes():
    torch = pytest.importorskip("torch")

    class Inputs(dict):
        def to(self, device):
            return self

    class Processor:
        def __call__(self, images, text, return_tensors):
            self.text = text
            return Inputs(input_ids=torch.zeros(1, 3), pixel_values=torch.zeros(1, 3, 8, 8))

        def post_process_grounded_object_detection(self, outputs, input_ids, threshold=0.25, text_threshold=0.25, target_sizes=None):
            self.kw = (threshold, text_threshold, target_sizes)
            return [{"boxes": torch.tensor([[-3.0, 2.0, 70.0, 20.0], [5.0, 5.0, 5.0, 9.0]]),
                     "scores": torch.tensor([0.7, 0.5]), "text_labels": ["green pepper", "pan"]}]

    processor = Processor()
    detector = GroundingDinoDetector(lambda **kw: "outputs", processor, box_threshold=0.4, text_threshold=0.2)
    found = detector.detect(np.zeros((S, S, 3), np.uint8), ["Green pepper", "pan."])
    assert processor.text == prompt_text(["Green pepper", "pan."]) == "green pepper. pan."
    assert processor.kw == (0.4, 0.2, [(S, S)])
    assert found == [Detection((0.0, 2.0, 64.0, 20.0), pytest.approx(0.7), "green pepper")]   # clipped; empty box dropped


@pytest.mark.skipif(not os.environ.get("REOI_TEST_SAM2_PATH"),
                    reason="REOI_TEST_SAM2_PATH (a SAM 2 .pt checkpoint) is not set")
def test_real_sam2():
    """REOI_TEST_SAM2_CONFIG names its config (default sam2.1 tiny); REOI_TEST_GROUNDING_DINO_PATH adds the detector."""
    settings = Settings(segmentation_backend="sam2", segmentation_sam2_checkpoint=Path(os.environ["REOI_TEST_SAM2_PATH"]),
                        segmentation_sam2_config=os.environ.get("REOI_TEST_SAM2_CONFIG", "configs/sam2.1/sam2.1_hiera_t.yaml"),
                        segmentation_detector_path=os.environ.get("REOI_TEST_GROUNDING_DINO_PATH") or None)
    backend = Sam2Segmentation.from_settings(settings)
    images = np.full((1, S, S, 3), 200, np.uint8)
    images[0, 20:40, 20:40] = (40, 168, 52)
    id_maps, instances = backend.segment(images, ["green pepper"])
    assert id_maps.shape == (1, S, S) and all(i.id == k for k, i in enumerate(instances[0], start=1))
