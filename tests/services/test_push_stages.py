"""The stages on a 96x96 top-down push-like scene (tests/spec/push_like.yaml and its colour prototypes):
segmentation with the spec's labels, plane depth, inpainting, all from the spec and settings alone."""

from pathlib import Path

import numpy as np
import pytest

from gateway.local import load_serving
from services.depth.backends.plane import PlaneDepth
from services.segmentation.backends.colour_model import Prototypes
from services.segmentation.backends.opencv import OpenCVSegmentation
from shared.contracts import DepthRequest, InpaintRequest, SegmentRequest
from shared.settings import Settings
from shared.spec import load_spec
from shared.tensors import encode_array

PROTOTYPES = Path(__file__).resolve().parents[1] / "spec" / "push_like_prototypes.json"
SPEC_PATH = str(PROTOTYPES.with_name("push_like.yaml"))
SPEC = load_spec(SPEC_PATH)


def scene() -> np.ndarray:
    """Table, a goal zone, a block, the round pusher and a purple novel object: 96x96x3 uint8."""
    image = np.full((96, 96, 3), (205, 203, 196), np.uint8)
    image[60:90, 60:90] = (115, 192, 115)
    image[30:40, 30:40] = (221, 115, 29)
    yy, xx = np.mgrid[:96, :96]
    image[(xx - 24) ** 2 + (yy - 24) ** 2 <= 16] = (38, 58, 192)
    image[20:30, 60:70] = (150, 40, 160)
    return image


@pytest.fixture
def settings():
    return Settings(spec=SPEC_PATH, segmentation_prototypes=PROTOTYPES)


def test_segmentation_finds_the_push_roles_at_96_px(settings):
    backend = OpenCVSegmentation.from_settings(settings)
    assert backend.spec_mismatches(SPEC) == [] and "push_like_prototypes.json" in backend.model
    ids, instances = backend.segment(scene()[None])
    by_label = {i.label: i for i in instances[0]}
    assert set(by_label) == {"robot", "target", "goal", "object"}
    assert ids[0][35, 35] == by_label["target"].id and ids[0][25, 65] == by_label["object"].id
    assert ids[0][24, 24] == by_label["robot"].id and ids[0][80, 80] == by_label["goal"].id


def test_the_kitchen_prototypes_do_not_fit_the_push_labels():
    assert OpenCVSegmentation().spec_mismatches(SPEC)           # block, goal_zone unknown to the kitchen's colours


def test_plane_depth_puts_the_pusher_nearest(settings):
    backend = PlaneDepth.from_settings(settings)
    assert backend.spec_mismatches(SPEC) == []
    depth = backend.estimate(scene()[None])[0]
    assert depth.dtype == np.float32 and depth.shape == (96, 96)
    assert depth[5, 5] == pytest.approx(1.0) and depth[80, 80] == pytest.approx(1.0)       # table, goal zone
    assert depth[24, 24] == pytest.approx(0.95) and depth[35, 35] == pytest.approx(0.97)   # pusher, block
    assert depth[25, 65] == pytest.approx(0.97)                                            # a novel object
    assert "plane(camera 1 m" in backend.model


def test_plane_depth_refuses_a_spec_without_a_plane_or_with_the_robot_below(settings):
    assert PlaneDepth.from_settings(settings).spec_mismatches(load_spec("kitchen"))
    with pytest.raises(ValueError, match="depth.plane"):
        PlaneDepth(None, Prototypes.load(PROTOTYPES))
    low = SPEC.depth.plane.model_copy(update={"heights_m": {"robot": 0.01, "object": 0.03}})
    spec = SPEC.model_copy(update={"depth": SPEC.depth.model_copy(update={"plane": low})})
    assert any("highest" in m for m in PlaneDepth(low, Prototypes.load(PROTOTYPES)).spec_mismatches(spec))


def test_the_spec_picks_the_plane_backend_and_the_servings_take_96_px(settings):
    assert settings.depth_backend == "plane"                   # from the spec's settings: section
    images = encode_array(scene()[None])
    depth = load_serving("depth", settings, SPEC).estimate(DepthRequest(images=images))
    assert depth.backend == "plane"
    seg = load_serving("segmentation", settings, SPEC).segment(SegmentRequest(images=images))
    assert len(seg.instances[0]) == 4
    mask = np.zeros((1, 96, 96), np.uint8)
    mask[0, 18:32, 58:72] = 1
    out = load_serving("inpainting", settings, SPEC).inpaint(InpaintRequest(images=images, masks=encode_array(mask)))
    filled = out.images.to_numpy("images")[0]
    assert filled.shape == (96, 96, 3) and abs(int(filled[25, 65, 1]) - 203) < 20   # the object is gone


def test_a_blurred_block_rim_joins_the_block_with_mix_rims():
    """A world model's blurred block: a ring of red-and-table mixes around it, far from both colours."""
    import dataclasses

    image = scene()
    ring = np.zeros((96, 96), bool)
    ring[27:43, 27:43] = True
    ring[30:40, 30:40] = False
    image[ring] = (0.5 * np.array([221, 115, 29]) + 0.5 * np.array([205, 203, 196])).astype(np.uint8)
    plain = OpenCVSegmentation(Prototypes.load(PROTOTYPES))
    mixed = OpenCVSegmentation(dataclasses.replace(Prototypes.load(PROTOTYPES), mix_rims=True))
    for backend, rim_label in ((plain, "object"), (mixed, "target")):
        ids, instances = backend.segment(image[None])
        labels = {i.id: i.label for i in instances[0]}
        assert labels[int(ids[0][28, 35])] == rim_label
    assert sum(i.label == "object" for i in mixed.segment(image[None])[1][0]) == 1      # the purple object stays
