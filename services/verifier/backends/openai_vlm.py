"""The VLM backend (`REOI_VERIFIER_BACKEND=openai`): both decisions asked of any OpenAI-compatible VLM.

Distractors (paper, appendix "Novel Distractor Identification"): one chat completion with the paper's
prompt and its three images -- frame 0, frame k of the safety-check rollout, the numbered mask overlay --
each a PNG data URL at the resolution it was predicted at (frames smaller than FRAME_PX, e.g. the kitchen's
64 px, are enlarged by whole-pixel repetition; nothing is ever shrunk). The answer ("[2, 5, 7]",
"Missing patches: [2, 8, 9]", prose around a list) names the flagged masks; numbers that are not ids of
the request's instances are dropped (logged), and only CANDIDATE_LABELS instances can be flagged (the
prompt's "objects on the white table": the robot, target, goal and supports never are). An answer with
no list at all raises (502 -> the gateway escalates) rather than guessing "no distractors".

Verification (paper, Method and appendix "Action Plan Verification and Selection"): ALL K plans go in
ONE request -- the system prompt, the instruction, then per plan a "Plan i:" label and one image of its
FRAMES_PER_PLAN sampled frames side by side. One request because the paper's VLM *selects* the plan
that best matches the instruction, a comparison across plans that K separate calls (each scored on
its own scale) cannot make; it is also one round trip instead of K. The cost: the server must accept
K images per prompt (vLLM: `--limit-mm-per-prompt`, see README_VLM.md). The answer is JSON asked
for with `response_format: json_schema` (VerifierAnswer); a server that rejects response_format (a
400/422 naming it) is asked once more without it, and never again with it in this process. Parsing is
tolerant (code fences, prose) and conservative (services/verifier/answers.py): what cannot be read
makes every plan unsafe; the VLM's `selected` plan is executed only if the VLM also judged it safe and
completing the task, else the request escalates. Per-plan scores are reported, never used to
override the VLM's choice.
"""

from __future__ import annotations

import logging

import numpy as np

from services.verifier.answers import AnswerParseError, parse_distractor_ids, parse_verdict
from services.verifier.backends.base import Judgement, VerifierBackend
from services.verifier.config import CANDIDATE_LABELS
from services.verifier.judge import Collider
from services.verifier.prompts import (
    DISTRACTOR_IMAGES, DISTRACTOR_PROMPT, VERIFY_SYSTEM_PROMPT, VerifierAnswer, sample_frame_indices, verify_user_prompt,
)
from services.verifier.vlm_client import ChatClient, VLMError, VLMRejected
from shared.contracts import DistractorScore, Instance
from shared.service import BadInput
from shared.settings import Settings
from shared.tensors import decode_image, encode_png

FRAME_PX = 256  # side a smaller frame (the kitchen's 64 px) is enlarged to, by pixel repetition, so a VLM can see it
FRAME_GAP_PX = 4  # black column between the sampled frames of a plan's image
DISTRACTOR_MAX_TOKENS = 256  # "[2, 8, 9]" plus whatever prose a chatty model adds
VERIFY_MAX_TOKENS = 400  # + VERIFY_TOKENS_PER_PLAN per plan: a JSON judgement per plan and the decision
VERIFY_TOKENS_PER_PLAN = 120
RESPONSE_FORMAT = {
    "type": "json_schema",
    "json_schema": {"name": "verifier_answer", "schema": VerifierAnswer.model_json_schema(), "strict": False},
}

log = logging.getLogger("reoi.verifier.vlm")


def upscale(rgb: np.ndarray, side: int = FRAME_PX) -> np.ndarray:
    """H,W,3 uint8 -> about side,side,3 by repeating pixels an integer number of times (never shrinks)."""
    factor = max(1, side // max(rgb.shape[:2]))
    return np.repeat(np.repeat(rgb, factor, axis=0), factor, axis=1)


def plan_strip(frames: np.ndarray) -> np.ndarray:
    """frames: T,H,W,3 uint8 of one plan -> its FRAMES_PER_PLAN sampled frames (last one included), upscaled
    and side by side left to right with FRAME_GAP_PX black columns between them."""
    tiles = [upscale(frames[t]) for t in sample_frame_indices(len(frames))]
    gap = np.zeros((tiles[0].shape[0], FRAME_GAP_PX, 3), np.uint8)
    parts = [tiles[0]]
    for tile in tiles[1:]:
        parts += [gap, tile]
    return np.concatenate(parts, axis=1)


def image_part(rgb: np.ndarray) -> dict:
    return {"type": "image_url", "image_url": {"url": "data:image/png;base64," + encode_png(rgb)}}


def text_part(text: str) -> dict:
    return {"type": "text", "text": text}


def distractor_messages(frame0: np.ndarray, frame_k: np.ndarray, overlay: np.ndarray) -> list[dict]:
    images = (upscale(frame0), upscale(frame_k), upscale(overlay))
    content = [text_part(DISTRACTOR_PROMPT)]
    for name, image in zip(DISTRACTOR_IMAGES, images):
        content += [text_part(f"{name}:"), image_part(image)]
    return [{"role": "user", "content": content}]


def verify_messages(instruction: str, frames: np.ndarray) -> list[dict]:
    """frames: K,T,H,W,3 uint8 -> the system prompt and one user turn with K labelled plan images."""
    content = [text_part(verify_user_prompt(instruction, len(frames)))]
    for i, plan in enumerate(frames):
        content += [text_part(f"Plan {i}:"), image_part(plan_strip(plan))]
    return [{"role": "system", "content": VERIFY_SYSTEM_PROMPT}, {"role": "user", "content": content}]


def _mentions_response_format(error: VLMRejected) -> bool:
    body = error.body.lower()
    return error.status in (400, 422) and ("response_format" in body or "json_schema" in body)


class OpenAIVLMBackend(VerifierBackend):
    name = "openai"

    def __init__(self, client: ChatClient, model: str):
        self.client = client
        self._model = model
        self.use_response_format = True  # turned off for good once the server rejects it

    @classmethod
    def from_settings(cls, settings: Settings) -> "OpenAIVLMBackend":
        missing = [env for env, value in (("REOI_VLM_BASE_URL", settings.vlm_base_url),
                                          ("REOI_VLM_MODEL", settings.vlm_model)) if not value]
        if missing:
            raise ValueError(f"REOI_VERIFIER_BACKEND=openai needs {' and '.join(missing)} "
                             "(the server's /v1 root URL and the model name it serves)")
        client = ChatClient(settings.vlm_base_url, settings.vlm_api_key, settings.vlm_timeout_s,
                            settings.vlm_max_retries, settings.vlm_backoff_s)
        return cls(client, settings.vlm_model)

    @property
    def model(self) -> str | None:
        return self._model

    def close(self) -> None:
        self.client.close()

    def _ask(self, messages: list[dict], max_tokens: int, structured: bool = False) -> str:
        payload = {"model": self._model, "messages": messages, "temperature": 0.0, "max_tokens": max_tokens}
        answer = None
        if structured and self.use_response_format:
            try:
                answer = self.client.complete({**payload, "response_format": RESPONSE_FORMAT})
            except VLMRejected as exc:
                if not _mentions_response_format(exc):
                    raise
                log.warning("the VLM server rejects response_format (%d); asking without it from now on", exc.status)
                self.use_response_format = False
        if answer is None:
            answer = self.client.complete(payload)
        log.debug("VLM answer: %.500s", answer)
        return answer

    def identify_distractors(
        self, frame0: np.ndarray, frame_k: np.ndarray, id_map: np.ndarray, instances: list[Instance],
        overlay: str | None, k: int, novelty: np.ndarray | None = None,
    ) -> list[DistractorScore]:
        # the VLM answers the paper's question from the images; the novelty map is not shown to it
        if overlay is None:
            raise BadInput("overlay", "the openai verifier backend needs the numbered mask overlay "
                                      "(segment with return_overlay=true)")
        if not instances:
            return []
        messages = distractor_messages(frame0, frame_k, decode_image(overlay, "overlay"))
        answer = self._ask(messages, DISTRACTOR_MAX_TOKENS)
        try:
            named = parse_distractor_ids(answer, [i.id for i in instances])
        except AnswerParseError as exc:
            raise VLMError(f"the VLM's distractor answer names no patches: {exc}") from None
        if named.rejected:
            log.warning("the VLM named patches %s that are not instances of this frame; ignored", named.rejected)
        return [self._score(instance, instance.id in named.ids) for instance in instances]

    @staticmethod
    def _score(instance: Instance, named: bool) -> DistractorScore:
        if not named:
            return DistractorScore(id=instance.id, score=0.0, flagged=False)
        if instance.label not in CANDIDATE_LABELS:
            return DistractorScore(id=instance.id, score=1.0, flagged=False,
                                   reason=f"named by the VLM, but a {instance.label} is never a distractor")
        return DistractorScore(id=instance.id, score=1.0, flagged=True, reason="named missing by the VLM")

    def verify(
        self, instruction: str, frames: np.ndarray, id_maps: np.ndarray, instances: list[list[list[Instance]]],
        depth: np.ndarray, statics: list[Collider],
    ) -> Judgement:
        """Reads only the (composited) RGB frames: the layers are the geometric backend's input."""
        max_tokens = VERIFY_MAX_TOKENS + VERIFY_TOKENS_PER_PLAN * len(frames)
        answer = self._ask(verify_messages(instruction, frames), max_tokens, structured=True)
        return parse_verdict(answer, len(frames))

