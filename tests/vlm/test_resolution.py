"""The VLM verifier judges frames at the resolution they were predicted at: a gateway on a 224-px spec sends
the verifier 224-px frames, and the openai backend passes them to the VLM pixel for pixel (only frames
smaller than FRAME_PX are enlarged, by whole-pixel repetition; nothing is brought down to 64 px)."""

from __future__ import annotations

import cv2
import numpy as np
from fastapi.testclient import TestClient

from gateway.app import create_app
from services.verifier.backends.openai_vlm import FRAME_GAP_PX
from services.verifier.prompts import sample_frame_indices
from services.verifier.serving import VerifierServing
from shared.settings import Settings
from shared.spec import load_spec
from shared.tensors import encode_png
from tests.auth_fixtures import ROBOT_HEADERS
from tests.gateway.fakes import FakeStages, scene
from tests.spec.helpers import write_spec
from tests.vlm.scene import decode_data_url

SIDE, PLANS, STEPS = 224, 3, 6
NATIVE = (("name: kitchen", "name: native224"), ("height: 64 ", f"height: {SIDE} "), ("width: 64 ", f"width: {SIDE} "))


def _gateway_requests(tmp_path):
    """What a gateway on the 224-px spec sends the verifier for a 224-px frame of the fake scene."""
    spec_file = write_spec(tmp_path, NATIVE)
    stages = FakeStages()
    stages.specs = dict.fromkeys(("world_model", "verifier"), load_spec(spec_file).info())
    frame = cv2.resize(scene(), (SIDE, SIDE), interpolation=cv2.INTER_NEAREST)
    frame[::2, ::2] //= 2                        # 1-px detail that any resize to 64 px would lose
    with TestClient(create_app(Settings(record_dir=tmp_path, spec=str(spec_file)), stages=stages), headers=ROBOT_HEADERS) as c:
        response = c.post("/v1/select", json={"observation": encode_png(frame), "plans": [[[0.0, 0.0, 0.3, 0.0]] * STEPS] * PLANS})
    assert response.status_code == 200 and response.json()["reason_code"] == "verified", response.text
    distractors, verify = stages.requests("verifier")
    return frame, distractors, verify


def test_the_gateway_sends_the_verifier_frames_at_the_spec_s_size(tmp_path):
    frame, distractors, verify = _gateway_requests(tmp_path)
    assert (distractors.frame0.to_numpy() == frame).all()                   # the observation itself
    assert distractors.frame_k.shape == [SIDE, SIDE, 3] and verify.frames.shape == [PLANS, STEPS, SIDE, SIDE, 3]


def test_the_vlm_sees_the_predicted_frames_pixel_for_pixel(tmp_path, backend, replay):
    _, distractors, verify = _gateway_requests(tmp_path)
    replay.queue("verify_ok")
    assert VerifierServing(backend).verify(verify).backend == "openai"
    (sent,) = replay.requests()
    images = [decode_data_url(p["image_url"]["url"]) for p in sent["body"]["messages"][1]["content"]
              if p["type"] == "image_url"]
    frames = verify.frames.to_numpy()
    picked = sample_frame_indices(STEPS)
    assert len(images) == PLANS
    for k, image in enumerate(images):
        assert image.shape == (SIDE, len(picked) * SIDE + (len(picked) - 1) * FRAME_GAP_PX, 3)
        for n, t in enumerate(picked):
            x0 = n * (SIDE + FRAME_GAP_PX)
            assert (image[:, x0:x0 + SIDE] == frames[k, t]).all()

    replay.reset()
    replay.queue("distractor_clean")
    VerifierServing(backend).identify_distractors(distractors)
    (sent,) = replay.requests()
    images = [decode_data_url(p["image_url"]["url"]) for p in sent["body"]["messages"][0]["content"]
              if p["type"] == "image_url"]
    assert (images[0] == distractors.frame0.to_numpy()).all() and images[1].shape == (SIDE, SIDE, 3)
