"""Distractor identification through the openai backend against the replay server: the answers the
paper's prompt gets, and the request it sends (prompt text, three decodable PNG images, model)."""

from __future__ import annotations

import numpy as np
import pytest

from services.verifier.prompts import DISTRACTOR_IMAGES, DISTRACTOR_PROMPT
from services.verifier.serving import VerifierServing
from services.verifier.vlm_client import VLMError
from shared.service import BadInput
from tests.vlm.conftest import MODEL
from tests.vlm.scene import decode_data_url, distractor_request


def identify(backend, replay, recording: str):
    replay.queue(recording)
    return VerifierServing(backend).identify_distractors(distractor_request())


@pytest.mark.parametrize(("recording", "flagged"), [
    ("distractor_clean", [2, 5]),             # "[2, 5]"
    ("distractor_missing_patches", [2, 8]),   # "Missing patches: [2, 8, 9]": 9 is the target, never flagged
    ("distractor_prose", [5, 8]),             # prose, an earlier list of present patches, the answer last
    ("distractor_out_of_range", [2]),         # "[2, 42]": 42 is no instance of the request
])
def test_answer_forms(backend, replay, recording, flagged):
    response = identify(backend, replay, recording)
    assert response.distractor_ids == flagged
    assert response.backend == "openai"
    assert [s.id for s in response.scores] == [1, 2, 5, 8, 9]  # one score per instance, in request order
    assert all(s.flagged == (s.id in flagged) for s in response.scores)


def test_a_named_target_is_reported_not_flagged(backend, replay):
    target = next(s for s in identify(backend, replay, "distractor_missing_patches").scores if s.id == 9)
    assert (target.flagged, target.score) == (False, 1.0) and "target" in target.reason


def test_an_answer_without_a_list_raises(backend, replay):
    with pytest.raises(VLMError, match="names no patches"):
        identify(backend, replay, "distractor_no_list")


def test_the_request_carries_the_prompt_and_three_pngs(backend, replay):
    identify(backend, replay, "distractor_clean")
    (sent,) = replay.requests()
    body = sent["body"]
    assert body["model"] == MODEL and body["temperature"] == 0.0 and "response_format" not in body
    (message,) = body["messages"]
    texts = [p["text"] for p in message["content"] if p["type"] == "text"]
    assert texts[0] == DISTRACTOR_PROMPT
    assert texts[1:] == [f"{name}:" for name in DISTRACTOR_IMAGES]
    images = [decode_data_url(p["image_url"]["url"]) for p in message["content"] if p["type"] == "image_url"]
    assert [im.shape for im in images] == [(256, 256, 3)] * 3
    request = distractor_request()
    frame0 = request.frame0.to_numpy()
    assert np.array_equal(images[0], np.repeat(np.repeat(frame0, 4, axis=0), 4, axis=1))  # nearest upscale
    assert np.array_equal(images[1], np.full((256, 256, 3), 235, np.uint8))
    assert (images[2][::32] == 0).all()  # the overlay, not frame 0 again


def test_no_instances_no_call(backend, replay):
    request = distractor_request()
    request.instances = []
    assert VerifierServing(backend).identify_distractors(request).distractor_ids == []
    assert replay.requests() == []


def test_the_overlay_is_required(backend, replay):
    with pytest.raises(BadInput, match="overlay"):
        VerifierServing(backend).identify_distractors(distractor_request(with_overlay=False))
    assert replay.requests() == []
