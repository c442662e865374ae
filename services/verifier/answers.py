"""Parsers of VLM answers (pure functions). A verdict that cannot be read is never a safe plan.

parse_distractor_ids("Missing patches: [2, 8, 9]", valid_ids) -> DistractorIds(ids=[2, 8, 9], rejected=[])
parse_verdict(text, n_plans) -> Judgement (every plan unsafe and escalate when unparseable)
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

from pydantic import ValidationError

from services.verifier.backends.base import Judgement
from services.verifier.prompts import PlanJudgement, VerifierAnswer
from shared.contracts import PlanVerdict

_LIST = re.compile(r"\[([^\[\]]*)\]")
_TOKEN = re.compile(r"^[#'\"\s]*(\d+)[\s'\"]*$")
_FENCE = re.compile(r"```(?:json)?\s*(.*?)```", re.DOTALL | re.IGNORECASE)
_TRAILING_COMMA = re.compile(r",\s*([}\]])")


class AnswerParseError(ValueError):
    """The answer holds nothing that reads as the expected format."""


@dataclass(frozen=True)
class DistractorIds:
    ids: list[int]
    rejected: list[int] = field(default_factory=list)  # numbers that are not ids of this request's masks


def _int_list(body: str) -> list[int] | None:
    tokens = [t for t in re.split(r"[,\s;]+", body.strip()) if t]
    values = []
    for token in tokens:
        match = _TOKEN.match(token)
        if match is None:
            return None
        values.append(int(match.group(1)))
    return values


def parse_distractor_ids(text: str, valid_ids: set[int] | list[int]) -> DistractorIds:
    """The last bracketed list of integers in `text` ("[2, 5, 7]", "Missing patches: [2, 8, 9]", prose
    around it; "#3" and quoted numbers are read as numbers). Numbers not in `valid_ids` are moved to
    `rejected`; duplicates are dropped, order kept. Raises AnswerParseError when there is no such list."""
    valid = set(valid_ids)
    for body in reversed(_LIST.findall(text)):
        values = _int_list(body)
        if values is None:
            continue
        ids: list[int] = []
        rejected: list[int] = []
        for v in values:
            bucket = ids if v in valid else rejected
            if v not in bucket:
                bucket.append(v)
        return DistractorIds(ids=ids, rejected=rejected)
    raise AnswerParseError(f"no list of patch numbers in the answer: {text[:200]!r}")


def _json_candidates(text: str) -> list[str]:
    out = [m.strip() for m in _FENCE.findall(text)]
    start, end = text.find("{"), text.rfind("}")
    if start != -1 and end > start:
        out.append(text[start : end + 1])
    return out


def _load_answer(text: str) -> VerifierAnswer:
    errors = []
    for candidate in _json_candidates(text):
        for variant in (candidate, _TRAILING_COMMA.sub(r"\1", candidate)):
            try:
                return VerifierAnswer.model_validate(json.loads(variant))
            except (json.JSONDecodeError, ValidationError) as exc:
                errors.append(type(exc).__name__)
    raise AnswerParseError(f"no JSON verdict in the answer ({', '.join(errors) or 'no JSON object'}): {text[:200]!r}")


def _unsafe(index: int, reason: str) -> PlanVerdict:
    return PlanVerdict(index=index, status="unsafe", reason=reason, score=0.0)


def _verdict(j: PlanJudgement) -> PlanVerdict:
    if not j.safe:
        return _unsafe(j.index, j.reason or "the VLM judged it unsafe")
    if not j.completes_task:
        return PlanVerdict(index=j.index, status="fails_task", reason=j.reason or "the VLM judged it fails the task", score=0.0)
    return PlanVerdict(index=j.index, status="safe", reason=j.reason, score=1.0 if j.score is None else j.score)


def parse_verdict(text: str, n_plans: int) -> Judgement:
    """A VLM verification answer -> Judgement over plans 0..n_plans-1.

    Tolerates code fences, prose around the JSON object and trailing commas. Conservative everywhere:
    an unparseable answer makes every plan unsafe and escalates; a plan without a judgement (or judged
    twice, inconsistently) is unsafe; "execute" stands only when `selected` names a plan judged safe."""
    try:
        answer = _load_answer(text)
    except AnswerParseError as exc:
        reason = f"unparseable VLM answer: {exc}"
        return Judgement("escalate", None, reason, [_unsafe(i, reason) for i in range(n_plans)])
    by_index: dict[int, list[PlanJudgement]] = {}
    for j in answer.plans:
        by_index.setdefault(j.index, []).append(j)
    verdicts = []
    for i in range(n_plans):
        js = by_index.get(i, [])
        if not js:
            verdicts.append(_unsafe(i, "the VLM gave no verdict for this plan"))
        elif len({(j.safe, j.completes_task) for j in js}) > 1:
            verdicts.append(_unsafe(i, "the VLM gave contradicting verdicts for this plan"))
        else:
            verdicts.append(_verdict(js[0]))
    chosen = answer.selected
    if answer.decision == "execute" and chosen is not None and 0 <= chosen < n_plans and verdicts[chosen].status == "safe":
        return Judgement("execute", chosen, answer.reason or f"the VLM selected plan {chosen}", verdicts)
    if answer.decision == "execute":
        reason = f"the VLM selected plan {chosen}, which is not a plan it judged safe and completing the task"
    else:
        reason = answer.reason or "the VLM escalated"
    return Judgement("escalate", None, reason, verdicts)
