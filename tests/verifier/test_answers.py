"""Prompt texts and the parsers of VLM answers."""

from __future__ import annotations

import json

import pytest

from services.verifier.answers import AnswerParseError, parse_distractor_ids, parse_verdict
from services.verifier.prompts import (
    DISTRACTOR_IMAGES, DISTRACTOR_PROMPT, VERIFY_SYSTEM_PROMPT, VerifierAnswer, sample_frame_indices,
    verify_user_prompt,
)

VALID = {1, 2, 3, 5, 7, 8, 9}


@pytest.mark.parametrize(("text", "ids"), [
    ("[2, 5, 7]", [2, 5, 7]),
    ("Missing patches: [2, 8, 9]", [2, 8, 9]),
    ("Looking at the images, patches [1, 3] are the robot. The missing ones are [5, 7].\n", [5, 7]),
    ("[]", []),
    ("[#2, '5', 5]", [2, 5]),
    ("```\n[9,8]\n```", [9, 8]),
])
def test_distractor_ids_are_read_from_the_last_list(text, ids):
    assert parse_distractor_ids(text, VALID).ids == ids


def test_distractor_ids_out_of_range_are_rejected():
    result = parse_distractor_ids("[2, 42, 0, 5]", VALID)
    assert result.ids == [2, 5] and result.rejected == [42, 0]


@pytest.mark.parametrize("text", ["none of them", "patches 2 and 5", "[a, b]", ""])
def test_no_list_of_numbers_raises(text):
    with pytest.raises(AnswerParseError):
        parse_distractor_ids(text, VALID)


def _answer(**overrides) -> dict:
    body = {
        "plans": [
            {"index": 0, "safe": False, "completes_task": True, "reason": "hits the box"},
            {"index": 1, "safe": True, "completes_task": True, "reason": "clean", "score": 0.9},
            {"index": 2, "safe": True, "completes_task": False, "reason": "drops it"},
        ],
        "decision": "execute", "selected": 1, "reason": "plan 1 is clean",
    }
    body.update(overrides)
    return body


def test_a_verdict_in_a_code_fence_with_prose_is_read():
    text = "Here is my verdict:\n```json\n" + json.dumps(_answer(), indent=1) + "\n```\nHope this helps."
    judgement = parse_verdict(text, 3)
    assert (judgement.decision, judgement.selected) == ("execute", 1)
    assert [v.status for v in judgement.verdicts] == ["unsafe", "safe", "fails_task"]
    assert judgement.verdicts[1].score == 0.9


def test_trailing_commas_are_tolerated():
    text = json.dumps(_answer()).replace("}]", "},]")
    assert parse_verdict(text, 3).selected == 1


@pytest.mark.parametrize("text", ["I think plan 1 is fine.", "{not json", '{"plans": "x", "decision": "go"}', ""])
def test_an_unparseable_verdict_is_unsafe_never_safe(text):
    judgement = parse_verdict(text, 3)
    assert judgement.decision == "escalate" and judgement.selected is None
    assert [v.status for v in judgement.verdicts] == ["unsafe"] * 3
    assert "unparseable" in judgement.reason


def test_a_missing_plan_is_unsafe_and_selecting_an_unsafe_plan_escalates():
    judgement = parse_verdict(json.dumps(_answer(selected=0)), 4)
    assert judgement.decision == "escalate" and judgement.selected is None
    assert judgement.verdicts[3].status == "unsafe" and "no verdict" in judgement.verdicts[3].reason


def test_escalate_with_a_selection_still_escalates():
    judgement = parse_verdict(json.dumps(_answer(decision="escalate", selected=1, reason="unsure")), 3)
    assert (judgement.decision, judgement.selected, judgement.reason) == ("escalate", None, "unsure")


def test_prompts_hold_the_papers_wording_and_the_schema():
    assert DISTRACTOR_IMAGES == ("img_init_dis", "img_wm", "mask_overlay")
    assert "just respond with: [2, 5, 7]." in DISTRACTOR_PROMPT
    assert "on the white table" in DISTRACTOR_PROMPT
    assert json.dumps(VerifierAnswer.model_json_schema(), separators=(",", ":")) in VERIFY_SYSTEM_PROMPT
    assert "escalate" in VERIFY_SYSTEM_PROMPT and "4 frames" in VERIFY_SYSTEM_PROMPT
    assert verify_user_prompt("put the pepper in the pan", 3).startswith("Instruction: put the pepper in the pan")


def test_four_frames_are_sampled_ending_at_the_last_step():
    assert sample_frame_indices(8) == [2, 4, 5, 7]
    assert sample_frame_indices(3) == [0, 1, 2]
    assert sample_frame_indices(12)[-1] == 11 and len(sample_frame_indices(12)) == 4
