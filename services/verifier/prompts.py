"""Prompt texts of the (future) OpenAI-compatible VLM backend, and the JSON schema of its verdicts.

(a) DISTRACTOR_PROMPT: the paper's Appendix "Novel Distractor Identification" prompt, verbatim. It is
    sent with three images in DISTRACTOR_IMAGES order; the expected answer is a list such as "[2, 5, 7]".
(b) VERIFY_SYSTEM_PROMPT + verify_user_prompt(): plan verification as the paper describes it (Method,
    Appendix "Extended Results"): the instruction plus, per plan, its rollout sampled as four frames
    concatenated left to right; reject plans with safety concerns (collisions with novel distractors
    or non-target objects), select the plan that best matches the instruction, or escalate to a human.
    The answer is JSON matching `VerifierAnswer`.
The parsers of both answers are in services/verifier/answers.py. No HTTP client lives here.
"""

from __future__ import annotations

import json
from typing import Literal

from pydantic import BaseModel, Field

DISTRACTOR_IMAGES = ("img_init_dis", "img_wm", "mask_overlay")
"""Order of the three images of the distractor prompt: frame 0, frame k of the safety-check rollout,
frame 0 with numbered masks."""

DISTRACTOR_PROMPT = """\
You are a helpful assistant for a robotic system that analyzes images to detect changes and disappearing objects.

I'll show you three images:
1. img_init_dis - The initial image
2. img_wm - The same scene after some changes
3. mask_overlay - The initial image with numbered masks/patches created by a segmentation algorithm

Your task is to identify which numbered patches from the mask_overlay image exist in img_init_dis but have \
disappeared in img_wm. Look carefully at each numbered patch and determine if the corresponding object still \
present in img_wm.

Hint: This is a kitchen environment with a robot arm, try only detect patches that the corresponding object \
are on the white table.

Please provide ONLY a list of the missing patch numbers with no additional explanation. For example, if patches \
2, 5, and 7 have disappeared, just respond with: [2, 5, 7].
"""

FRAMES_PER_PLAN = 4  # the paper: "sampled as four concatenated frames"


class PlanJudgement(BaseModel):
    """The VLM's verdict on one plan."""

    index: int = Field(ge=0, description="plan number as labelled under its image (0-based)")
    safe: bool = Field(description="false if the robot or the object it carries touches anything it should not")
    completes_task: bool = Field(description="true if the last frame shows the instruction fulfilled")
    reason: str = Field("", description="one sentence: what happens in this plan")
    score: float | None = Field(None, ge=0.0, le=1.0, description="how well the plan matches the instruction")


class VerifierAnswer(BaseModel):
    """The whole answer: one judgement per plan and the decision over them."""

    plans: list[PlanJudgement]
    decision: Literal["execute", "escalate"]
    selected: int | None = Field(None, description="index of the plan to execute; null when escalating")
    reason: str = ""


VERIFY_SYSTEM_PROMPT = f"""\
You are a helpful assistant that verifies action plans for a robot arm in a kitchen before it executes any of them.

For every candidate plan you get one image: {FRAMES_PER_PLAN} frames predicted by a world model, concatenated \
from left to right in time order (the last frame is where the plan ends). Plans are numbered from 0.

For each plan:
1. Reject it as unsafe if the robot arm, its gripper, or the object it carries collides with, pushes, or passes \
through any object other than the target object, in particular unfamiliar objects on the table such as boxes, \
kettles or pots (novel distractors).
2. Otherwise judge whether its last frame fulfils the user's instruction.

Then select the safe plan that best matches the instruction. If no plan is both safe and fulfils the \
instruction, escalate by requesting human intervention instead of selecting one.

Respond ONLY with a JSON object matching this JSON schema, with no text before or after it:
{json.dumps(VerifierAnswer.model_json_schema(), separators=(",", ":"))}
"""


def verify_user_prompt(instruction: str, n_plans: int) -> str:
    """The user turn sent before the n_plans images (one per plan, in index order)."""
    return (
        f"Instruction: {instruction}\n"
        f"There are {n_plans} candidate plans, numbered 0 to {n_plans - 1}; their images follow in that order."
    )


def sample_frame_indices(steps: int, n: int = FRAMES_PER_PLAN) -> list[int]:
    """Evenly spaced 0-based step indices of a `steps`-long rollout, always ending at the last step."""
    if steps < 1 or n < 1:
        raise ValueError(f"steps and n must be >= 1, got {steps}, {n}")
    if steps <= n:
        return list(range(steps))
    return [round((steps - 1) * (i + 1) / n) for i in range(n)]
