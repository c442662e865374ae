"""Segmentation service: HTTP layer over a fake backend, input errors, overlays, the OpenCV backend
on generated images and on simulator renders (which must never be imported by the service)."""

from __future__ import annotations

import base64

import numpy as np
import pytest

from services.segmentation.app import create_app
from services.segmentation.backends.base import SegmentationBackend
from services.segmentation.backends.opencv import OpenCVSegmentation
from services.segmentation.overlay import OVERLAY_SIZE
from shared.constants import IMAGE_SIZE
from shared.contracts import Instance, SegmentResponse
from shared.tensors import decode_image

from tests.services.conftest import check_readiness_waits_for_backend, client_with_backend, error_fields, frames, tensor_json

TABLE = (214, 212, 204)


class FakeSegmentation(SegmentationBackend):
    """One square `object` instance per image."""

    name = "fake"

    def segment(self, images, prompts=None):
        id_maps = np.zeros(images.shape[:3], np.int32)
        id_maps[:, 8:16, 8:16] = 1
        one = Instance(id=1, label="object", name="object", score=0.9, bbox=[8, 8, 16, 16], area=64)
        return id_maps, [[one] for _ in images]


@pytest.fixture(scope="module")
def opencv() -> OpenCVSegmentation:
    return OpenCVSegmentation()


def test_segment_with_overlays_through_http():
    with client_with_backend(create_app, FakeSegmentation()) as client:
        response = client.post("/v1/segment", json={"images": tensor_json(frames(3)), "return_overlay": True})
    assert response.status_code == 200, response.text
    out = SegmentResponse.model_validate(response.json())
    assert out.id_maps.to_numpy().shape == (3, IMAGE_SIZE, IMAGE_SIZE) and out.id_maps.dtype == "uint8"  # few ids: one byte each
    assert [len(i) for i in out.instances] == [1, 1, 1] and out.backend == "fake"
    assert len(out.overlays) == 3
    assert decode_image(out.overlays[0]).shape == (OVERLAY_SIZE, OVERLAY_SIZE, 3)


def test_no_overlays_unless_asked():
    with client_with_backend(create_app, FakeSegmentation()) as client:
        assert client.post("/v1/segment", json={"images": tensor_json(frames(1))}).json()["overlays"] is None


@pytest.mark.parametrize(
    "images, status",
    [
        (dict(dtype="uint8", shape=[1, IMAGE_SIZE, IMAGE_SIZE, 3], data="@@not base64@@"), 422),
        (tensor_json(frames(1).astype(np.float32)), 422),                        # wrong dtype
        (tensor_json(frames(1)[:, :32]), 422),                                   # wrong shape
        (tensor_json(np.zeros((0, IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)), 422),  # empty batch
        (dict(dtype="uint8", shape=[2, IMAGE_SIZE, IMAGE_SIZE, 3], data=tensor_json(frames(1))["data"]), 422),
    ],
)
def test_bad_images_are_422_naming_the_field(images, status):
    with client_with_backend(create_app, FakeSegmentation()) as client:
        response = client.post("/v1/segment", json={"images": images})
    assert response.status_code == status and error_fields(response) == ["images"]


def test_oversized_body_is_413():
    with client_with_backend(create_app, FakeSegmentation(), max_body_mb=0.05) as client:
        assert client.post("/v1/segment", json={"images": tensor_json(frames(8))}).status_code == 413


def test_readiness_waits_for_the_backend():
    check_readiness_waits_for_backend(create_app, "segmentation", FakeSegmentation(),
                                      lambda client: client.post("/v1/segment", json={"images": tensor_json(frames(1))}))


def test_service_never_imports_torch_or_sim():
    import subprocess
    import sys

    code = ("import sys, services.segmentation.app, services.segmentation.backends.opencv, services.inpainting.app, "
            "services.inpainting.backends.opencv; bad = [m for m in ('torch', 'sim') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_generated_scene_known_classes_and_a_novel_object(opencv):
    image = np.zeros((IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
    image[:] = (88, 92, 104)                                     # wall
    image[20:] = (np.array(TABLE) * 0.9).astype(np.uint8)        # table top
    image[30:38, 10:18] = (40, 168, 52)                          # pepper
    image[28:42, 30:44] = (int(34 * 0.9), int(34 * 0.9), int(36 * 0.9))   # pan
    image[44:54, 48:58] = (124, 70, 178)                         # a purple pot: novel
    image[50:54, 4:8] = (150, 84, 48)                            # 16 px of board: found, not an object
    id_maps, instances = opencv.segment(image[None])
    by_name = {i.name: i for i in instances[0]}
    assert by_name["pepper"].label == "target" and by_name["pepper"].bbox == [10, 30, 18, 38]
    assert by_name["pan"].label == "goal" and by_name["pan"].area == 14 * 14
    assert by_name["object"].bbox == [48, 44, 58, 54] and by_name["object"].score > 0.5
    assert [i.id for i in instances[0]] == list(range(1, len(instances[0]) + 1))
    labels = [i.label for i in instances[0]]
    assert labels == sorted(labels, key=["robot", "target", "goal", "support", "object"].index)
    assert (id_maps[0][image.sum(-1) == (np.array(TABLE) * 0.9).astype(np.uint8).sum()] == 0).all()


def test_shaded_table_and_blur_rims_are_not_objects(opencv):
    image = np.zeros((IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
    shade = np.linspace(0.55, 1.05, IMAGE_SIZE)[:, None, None]
    image[:] = (np.array(TABLE) * shade).astype(np.uint8)        # table, dark to bright
    image[20:30, 20:30] = (40, 168, 52)
    blurred = __import__("cv2").GaussianBlur(image, (5, 5), 1.2)
    _, instances = opencv.segment(np.stack([image, blurred]))
    for found in instances:
        assert [i.name for i in found] == ["pepper"]


def _table(shade: float = 0.9) -> np.ndarray:
    return np.full((IMAGE_SIZE, IMAGE_SIZE, 3), (np.array(TABLE) * shade).astype(np.uint8), np.uint8)


def test_two_touching_novel_objects_get_two_ids_a_checkered_one_one(opencv):
    import cv2

    touching = _table()
    touching[20:34, 10:22] = (124, 70, 178)                    # purple pot
    touching[20:34, 22:34] = (24, 150, 152)                    # teal kettle against it
    checker = _table()
    for i in range(4):
        for j in range(4):
            checker[20 + 3 * i:23 + 3 * i, 10 + 3 * j:13 + 3 * j] = (40, 80, 212) if (i + j) % 2 else (246, 212, 40)
    blurred = cv2.GaussianBlur(touching, (0, 0), 1.0)
    _, instances = opencv.segment(np.stack([touching, checker, blurred]))
    objects = [[i for i in found if i.name == "object"] for found in instances]
    assert sorted(o.bbox for o in objects[0]) == [[10, 20, 22, 34], [22, 20, 34, 34]]
    assert len(objects[1]) == 1 and objects[1][0].bbox == [10, 20, 22, 32]
    assert len(objects[2]) == 2


def _components(mask: np.ndarray) -> int:
    import cv2

    return cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)[0] - 1


def test_scattered_pattern_pixels_survive_but_do_not_join_two_objects():
    """`_patterned`: a checker of single unknown pixels (what a 64 px render leaves of a checkered box) is an
    object; a 1-px rim is not; a pattern between two kept objects is split between them, not a bridge."""
    raw = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.uint8)
    ys, xs = np.mgrid[10:22, 10:22]
    raw[10:22, 10:22] = (ys + xs) % 2 == 0                      # 50 % of the pixels, none 4-connected
    raw[40, 5:30] = 1                                           # a colour-mix line at an edge
    none = np.zeros_like(raw)
    out = OpenCVSegmentation._patterned(raw, none, none.astype(bool))
    # the pattern's outer pixels see less than TEXTURE_DENSITY in their window: the watershed adds them later
    assert out[12:20, 12:20].all() and not out[:9].any() and _components(out) == 1
    assert not out[40].any()
    taken = np.zeros_like(raw, bool)
    taken[10:22, 22:30] = True                                  # a known instance right against the pattern
    near_known = OpenCVSegmentation._patterned(raw, none, taken)
    assert not near_known[10:22, 20:22].any() and near_known[12:20, 12:18].all()   # kept >= 3 px from it

    kept = np.zeros_like(raw)
    kept[30:40, 10:16] = kept[30:40, 30:36] = 1                 # two objects the opening kept
    between = kept.copy()
    between[32:38, 17:30] = ((np.mgrid[32:38, 17:30].sum(0)) % 2 == 0)
    out = OpenCVSegmentation._patterned(between, kept, none.astype(bool))
    assert _components(out) == 2 and out[32:38, 17:30].mean() > 0.5
    assert (out >= kept).all()                                  # the kept objects lose no pixel
    # a third object 3 px below, in a blob of its own and nearer to the pattern's middle than either
    # object: no pattern pixel goes to it (that left a cut-off 1-px piece)
    kept[41:44, 18:28] = between[41:44, 18:28] = 1
    out = OpenCVSegmentation._patterned(between, kept, none.astype(bool))
    assert _components(out) == 3 and out[32:38, 17:30].mean() > 0.5


sim = pytest.importorskip("sim.simulator")


@pytest.fixture(scope="module")
def sim_renders():
    from sim.distractor_spec import DEFAULT_FILE, load_distractors

    specs = load_distractors(DEFAULT_FILE)
    observations = [sim.Simulator.from_seed(seed, specs if seed % 2 else None) for seed in range(6)]
    return [(s, s.observe()) for s in observations]


def _iou(a, b) -> float:
    return float(np.logical_and(a, b).sum() / max(1, np.logical_or(a, b).sum()))


def test_sim_renders_pepper_pan_robot_found(opencv, sim_renders):
    images = np.stack([o.rgb for _, o in sim_renders])
    id_maps, instances = opencv.segment(images)
    for (simulator, observation), id_map, found in zip(sim_renders, id_maps, instances):
        names = {i.name: i.id for i in found}
        truth = {i.name: i.id for i in simulator.instance_table}
        for name in ("robot", "pepper", "pan"):
            assert name in names, (simulator.scene.seed, [i.name for i in found])
            assert _iou(id_map == names[name], observation.instances == truth[name]) > 0.5, name


def test_sim_novel_distractors_become_objects(opencv, sim_renders):
    """Most of every visible distractor is `object` pixels (two touching distractors may share one id)."""
    with_distractors = [(s, o) for s, o in sim_renders if s.scene.distractors]
    id_maps, instances = opencv.segment(np.stack([o.rgb for _, o in with_distractors]))
    known = {"robot", "pepper", "pan", "cutting_board", "stove", "spoon"}
    checked = 0
    for (simulator, observation), id_map, found in zip(with_distractors, id_maps, instances):
        objects = np.isin(id_map, [i.id for i in found if i.name == "object"])
        for info in simulator.instance_table:
            truth = observation.instances == info.id
            if info.name not in known and truth.sum() >= 20:
                assert objects[truth].mean() > 0.6, (simulator.scene.seed, info.name)
                checked += 1
        assert objects[np.isin(observation.instances, [0, 1, 2, 3])].mean() < 0.05    # not table, robot, pepper, pan
    assert checked > 0


def test_a_checkered_crate_under_the_arm_is_an_object(opencv):
    """alt.json's checker crate whose colours mix to near-table and near-gripper at 64 px (the opening used
    to erase it whole, and a robot-coloured band joined the crate behind it)."""
    from sim.distractor_spec import load_distractors

    scene = sim.Simulator.from_seed(1152411295, distractors=load_distractors("sim/distractors/alt.json"),
                                    n_distractors=(1, 3))
    observation = scene.observe()
    id_map, instances = opencv.segment(observation.rgb[None])
    objects = np.isin(id_map[0], [i.id for i in instances[0] if i.label == "object"])
    crates = [i.id for i in scene.instance_table if i.name == "checker_crate"]
    assert len(crates) == 2
    assert all(objects[observation.instances == c].mean() >= 0.4 for c in crates)
    majority = [np.bincount(id_map[0][(observation.instances == c) & objects]).argmax() for c in crates]
    assert majority[0] != majority[1]                           # two crates, two objects


def test_overlay_numbers_each_instance(opencv, sim_renders):
    from services.segmentation.overlay import render_overlay

    _, observation = sim_renders[1]
    id_maps, instances = opencv.segment(observation.rgb[None])
    overlay = render_overlay(observation.rgb, id_maps[0], instances[0])
    assert overlay.shape == (OVERLAY_SIZE, OVERLAY_SIZE, 3) and overlay.dtype == np.uint8
    white = (overlay == 255).all(-1)                            # id digits are drawn in white
    assert white.sum() > 10 * len(instances[0])
    assert base64.b64decode(__import__("shared.tensors", fromlist=["encode_png"]).encode_png(overlay))[:4] == b"\x89PNG"


def test_a_novel_object_touching_the_spoon_is_not_the_spoons_blurred_rim(opencv):
    """An unknown colour near enough to known ones to pass for a blurred mix (median distance < BLUR_DISTANCE),
    touching the spoon, is an object of its own: the spoon takes no rims (NO_RIM_LABELS; issue 14, a third of the
    calibration misses were a distractor inside the spoon's segment)."""
    from services.segmentation.backends.mask_ops import BLUR_DISTANCE

    image = _table()
    image[30:34, 14:30] = (np.array((150, 160, 182)) * 0.9).astype(np.uint8)    # the spoon
    image[26:38, 30:40] = (122, 189, 176)                                       # a dull teal box against it
    idx = opencv.colours.index(image)
    _, distance = opencv.colours.classify(idx, opencv.table_region(idx))
    assert np.median(distance[26:38, 30:40]) < BLUR_DISTANCE                    # a rim candidate by colour
    id_maps, instances = opencv.segment(image[None])
    by_name = {}
    for inst in instances[0]:
        by_name.setdefault(inst.name, []).append(inst)
    assert by_name["spoon"][0].bbox == [14, 30, 30, 34]
    assert [o.bbox for o in by_name["object"]] == [[30, 26, 40, 38]]


def test_the_hull_of_the_row_ends_is_the_hull_of_every_pixel():
    import cv2

    from services.segmentation.backends.mask_ops import row_ends

    rng = np.random.default_rng(0)
    for n in range(40):
        mask = np.zeros((64, 64), np.uint8)
        x0, y0 = rng.integers(0, 40, 2)
        mask[y0:y0 + rng.integers(2, 24), x0:x0 + rng.integers(2, 24)] = 1    # flat top and bottom edges
        cv2.circle(mask, tuple(int(v) for v in rng.integers(0, 64, 2)), int(rng.integers(1, 12)), 1, -1)
        if n % 2:
            mask &= rng.random(mask.shape) < 0.7                                 # ragged, holes
        if not mask.any():
            continue
        every = cv2.convexHull(cv2.findNonZero(mask))
        assert np.array_equal(cv2.convexHull(row_ends(mask.astype(bool))), every), n


def test_a_spoon_coloured_object_apart_from_the_spoon_is_an_instance_of_its_own(opencv):
    """The spoon's colour class holds a lavender box standing apart from the spoon; it used to be one `spoon`
    instance with two components, its box around both (no detection box matched the distractor). An `object`
    label's known instance is one instance per 8-connected part (SEPARATE_LABELS; issue 14)."""
    image = _table()
    image[30:34, 14:30] = (np.array((150, 160, 182)) * 0.9).astype(np.uint8)    # the spoon
    image[40:50, 40:48] = (165, 150, 207)                                       # a lavender box, spoon class
    id_maps, instances = opencv.segment(image[None])
    spoons = sorted((i for i in instances[0] if i.name == "spoon"), key=lambda i: i.bbox)
    assert [i.bbox for i in spoons] == [[14, 30, 30, 34], [40, 40, 48, 50]]
    assert all(i.label == "object" for i in spoons)
    assert {int(id_maps[0][32, 20]), int(id_maps[0][45, 44])} == {i.id for i in spoons}


def test_the_robots_parts_stay_one_instance(opencv):
    """Only `object` instances are split: the robot (arm and a gripper apart from it) stays one instance."""
    image = _table()
    image[10:30, 20:26] = (236, 122, 30)                                          # arm
    image[34:40, 40:46] = (58, 68, 104)                                           # gripper apart from it
    _, instances = opencv.segment(image[None])
    assert [i.name for i in instances[0]].count("robot") == 1
