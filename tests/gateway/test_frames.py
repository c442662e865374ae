"""Camera frames of any size: brought once to the spec's camera size (crop or letterbox, antialiased), and a
224x224 or 480x640 frame of a scene gets the same decision as its 64x64 frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app
from gateway.frames import FrameMap, crop_window, fit_frame, frame_map
from shared.settings import Settings
from shared.tensors import encode_png
from tests.gateway.fakes import TABLE, FakeStages, scene
from tests.spec.helpers import write_spec
from tests.auth_fixtures import ROBOT_HEADERS

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 3


def test_a_frame_of_the_right_size_is_untouched():
    image = scene()
    assert fit_frame(image, 64, 64) is image


def test_crop_takes_the_centred_window_then_resizes():
    assert crop_window(480, 640, 64, 64) == (slice(0, 480), slice(80, 560))
    assert crop_window(640, 480, 48, 64) == (slice(140, 500), slice(0, 480))
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[:, 80:560] = 200                           # the centre square is grey, the sides black
    out = fit_frame(frame, 64, 64, "crop")
    assert out.shape == (64, 64, 3) and (out == 200).all()


def test_letterbox_keeps_the_whole_frame_inside_black_bars():
    frame = np.full((480, 640, 3), 200, np.uint8)
    out = fit_frame(frame, 64, 64, "letterbox")
    assert out.shape == (64, 64, 3) and (out[:8] == 0).all() and (out[-8:] == 0).all() and (out[16:48] == 200).all()


def test_shrinking_is_antialiased():
    stripes = np.zeros((256, 256, 3), np.uint8)
    stripes[:, ::2] = 255                            # 1-px stripes: point sampling would give all black or white
    out = fit_frame(stripes, 64, 64)
    assert np.abs(out.astype(int) - 127).max() <= 1


def _large(height: int, width: int) -> np.ndarray:
    """The fake scene enlarged to a height x height square, centred on table-coloured sides."""
    square = cv2.resize(scene(), (height, height), interpolation=cv2.INTER_NEAREST)
    frame = np.empty((height, width, 3), np.uint8)
    frame[:] = TABLE
    x0 = (width - height) // 2
    frame[:, x0:x0 + height] = square
    return frame


@pytest.mark.parametrize("height, width", [(224, 224), (480, 640)])
def test_large_frames_get_the_decision_of_the_64_px_frame(tmp_path, height, width):
    with TestClient(create_app(Settings(record_dir=tmp_path), stages=FakeStages()), headers=ROBOT_HEADERS) as client:
        small = client.post("/v1/select", json={"observation": encode_png(scene()), "plans": PLANS}).json()
        response = client.post("/v1/select", json={"observation": encode_png(_large(height, width)), "plans": PLANS})
    assert response.status_code == 200, response.text
    large = response.json()
    assert (large["decision"], large["selected"]) == (small["decision"], small["selected"]) == ("execute", small["selected"])
    assert [p["status"] for p in large["plans"]] == [p["status"] for p in small["plans"]]
    assert [d["mask_id"] for d in large["distractors"]] == [d["mask_id"] for d in small["distractors"]]
    x0, scale = (width - height) // 2, height / 64     # the boxes are in the large frame's pixels
    for box_small, box_large in zip((d["bbox"] for d in small["distractors"]), (d["bbox"] for d in large["distractors"])):
        want = [x0 + box_small[0] * scale, box_small[1] * scale, x0 + box_small[2] * scale, box_small[3] * scale]
        assert np.abs(np.subtract(box_large, want)).max() <= 1, (box_large, want)


def test_boxes_map_back_through_the_crop():
    camera = frame_map(480, 640, 64, 64, "crop")          # the centre 480x480 window, 7.5 camera px per px
    assert camera.box_to_camera([0, 0, 64, 64]) == [80, 0, 560, 480]
    assert camera.box_to_camera([8, 8, 16, 16]) == [140, 60, 200, 120]
    assert frame_map(64, 64, 64, 64).box_to_camera([3, 4, 5, 6]) == [3, 4, 5, 6] and frame_map(64, 64, 64, 64) == FrameMap(64, 64)
    tall = frame_map(640, 480, 48, 64, "crop")             # rows 140..500 of a portrait frame, 7.5 px per px
    assert tall.box_to_camera([0, 0, 64, 48]) == [0, 140, 480, 500]


def test_boxes_map_back_through_the_letterbox():
    camera = frame_map(480, 640, 64, 64, "letterbox")      # the frame fills rows 8..56, 10 camera px per px
    assert camera.box_to_camera([0, 8, 64, 56]) == [0, 0, 640, 480]
    assert camera.box_to_camera([10, 18, 20, 28]) == [100, 100, 200, 200]
    assert camera.box_to_camera([0, 0, 64, 8]) == [0, 0, 640, 1]  # inside the bar: clipped to the frame's edge
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[100:200, 100:200] = 255                          # what the fitted frame shows at [10, 18, 20, 28]
    fitted = fit_frame(frame, 64, 64, "letterbox")
    ys, xs = np.nonzero(fitted[..., 0] > 127)
    assert camera.box_to_camera([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]) == [100, 100, 200, 200]


def test_letterboxed_request_answers_boxes_in_camera_pixels(tmp_path):
    spec = write_spec(tmp_path, (("fit: crop ", "fit: letterbox "),))
    frame = cv2.resize(scene(), (128, 128), interpolation=cv2.INTER_NEAREST)
    wide = np.empty((128, 256, 3), np.uint8)
    wide[:] = TABLE
    wide[:, 64:192] = frame                                 # the scene at 2 camera px per px, 64 px from the left
    with TestClient(create_app(Settings(record_dir=tmp_path, spec=str(spec)), stages=FakeStages()), headers=ROBOT_HEADERS) as c:
        small = c.post("/v1/select", json={"observation": encode_png(scene()), "plans": PLANS}).json()
        large = c.post("/v1/select", json={"observation": encode_png(wide), "plans": PLANS}).json()
    assert small["distractors"] and len(large["distractors"]) == len(small["distractors"])
    for a, b in zip(small["distractors"], large["distractors"]):
        x0, y0, x1, y1 = a["bbox"]      # fitted: the wide frame at 1/4 on rows 16..48, so a box is 4 camera px coarse
        assert np.abs(np.subtract(b["bbox"], [64 + 2 * x0, 2 * y0, 64 + 2 * x1, 2 * y1])).max() <= 4, (a, b)


def test_frames_over_the_pixel_limit_are_refused(tmp_path):
    with TestClient(create_app(Settings(record_dir=tmp_path, max_image_pixels=100_000), stages=FakeStages()), headers=ROBOT_HEADERS) as c:
        response = c.post("/v1/select", json={"observation": encode_png(_large(480, 640)), "plans": PLANS})
    assert response.status_code == 422 and response.json()["detail"][0]["field"] == "observation"
    assert "more than the limit of 100000" in response.text


def test_the_spec_chooses_letterbox(tmp_path):
    spec = write_spec(tmp_path, (("fit: crop ", "fit: letterbox "),))
    stages = FakeStages()
    with TestClient(create_app(Settings(record_dir=tmp_path, spec=str(spec)), stages=stages), headers=ROBOT_HEADERS) as c:
        c.post("/v1/select", json={"observation": encode_png(np.full((32, 64, 3), 200, np.uint8)), "plans": PLANS})
    seen = stages.requests("world_model")[0].observations.to_numpy()[0]
    assert seen.shape == (64, 64, 3) and (seen[:8] == 0).all() and (seen[24:40] == 200).all()
