"""Plan verification through the openai backend against the replay server: verdicts, the fail-closed
parse, the response_format fallback, and the request it sends (one image of four frames per plan)."""

from __future__ import annotations

import numpy as np
import pytest

from services.verifier.prompts import VERIFY_SYSTEM_PROMPT, VerifierAnswer, sample_frame_indices, verify_user_prompt
from services.verifier.serving import VerifierServing
from services.verifier.vlm_client import VLMRejected
from tests.vlm.conftest import MODEL
from tests.vlm.scene import decode_data_url, verify_request

PLANS, STEPS = 3, 6


def verify(backend, replay, *recordings: str):
    replay.queue(*recordings)
    return VerifierServing(backend).verify(verify_request(PLANS, STEPS))


def test_selects_the_plan_the_vlm_judged_safe(backend, replay):
    response = verify(backend, replay, "verify_ok")
    assert (response.decision, response.selected, response.backend) == ("execute", 1, "openai")
    assert [v.status for v in response.verdicts] == ["unsafe", "safe", "fails_task"]
    assert response.verdicts[1].score == 0.9 and "box" in response.verdicts[0].reason


def test_a_malformed_verdict_is_unsafe(backend, replay):
    response = verify(backend, replay, "verify_malformed")
    assert (response.decision, response.selected) == ("escalate", None)
    assert [v.status for v in response.verdicts] == ["unsafe"] * PLANS
    assert all("unparseable" in v.reason for v in response.verdicts)


def test_the_request_asks_for_the_json_schema_with_one_image_per_plan(backend, replay):
    verify(backend, replay, "verify_ok")
    (sent,) = replay.requests()
    body = sent["body"]
    assert body["model"] == MODEL
    assert body["response_format"]["type"] == "json_schema"
    assert body["response_format"]["json_schema"]["schema"] == VerifierAnswer.model_json_schema()
    system, user = body["messages"]
    assert system == {"role": "system", "content": VERIFY_SYSTEM_PROMPT}
    instruction = verify_request().instruction
    texts = [p["text"] for p in user["content"] if p["type"] == "text"]
    assert texts == [verify_user_prompt(instruction, PLANS)] + [f"Plan {i}:" for i in range(PLANS)]
    images = [decode_data_url(p["image_url"]["url"]) for p in user["content"] if p["type"] == "image_url"]
    assert len(images) == PLANS
    picked = sample_frame_indices(STEPS)
    assert len(picked) == 4 and picked[-1] == STEPS - 1
    for k, image in enumerate(images):
        assert image.shape == (256, 4 * 256 + 3 * 4, 3)  # four upscaled frames, 4 px gaps
        tile_starts = [i * (256 + 4) for i in range(4)]
        grey = [int(image[128, x + 128, 0]) for x in tile_starts]
        assert grey == [10 * (k * STEPS + t) + 5 for t in picked]  # plan k's sampled frames, in time order
        assert (image[:, 256:260] == 0).all()


def test_response_format_rejected_falls_back_once_and_is_remembered(backend, replay):
    first = verify(backend, replay, "response_format_unsupported", "verify_fenced")
    second = verify(backend, replay, "verify_fenced")
    assert (first.decision, first.selected) == (second.decision, second.selected) == ("execute", 1)
    sent = [r["body"] for r in replay.requests()]
    assert ["response_format" in b for b in sent] == [True, False, False]
    assert sent[1]["messages"] == sent[0]["messages"]
    assert not backend.use_response_format


def test_another_400_is_not_taken_for_a_response_format_problem(backend, replay):
    replay.queue("bad_request_other")
    with pytest.raises(VLMRejected, match="400.*image"):
        VerifierServing(backend).verify(verify_request(PLANS, STEPS))
    assert len(replay.requests()) == 1 and backend.use_response_format


def test_a_single_step_plan_sends_its_one_frame(backend, replay):
    replay.queue("verify_ok")
    VerifierServing(backend).verify(verify_request(plans=1, steps=1))
    image = decode_data_url(replay.requests()[0]["body"]["messages"][1]["content"][2]["image_url"]["url"])
    assert image.shape == (256, 256, 3) and np.unique(image).tolist() == [5]
