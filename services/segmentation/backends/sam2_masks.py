"""Masks of a promptable segmenter (SAM 2, Grounded-SAM2) -> our id map and Instance list.

Labels. A detector phrase (or a prompt) maps to a label by the first of:
  1. an explicit prompt "label: phrase" (e.g. "target: red apple", "goal: blue bowl"): that label
     for detections of that phrase;
  2. keywords, matched as whole words in the phrase, in this order:
       robot   robot, arm, gripper, hand, end effector
       target  pepper (the instruction's object to move)
       goal    pan, pot (where it goes)
       support cutting board, board, stove, burner, tray, plate
       background: table, floor, wall, background, counter (dropped: id 0)
  3. otherwise "object" (a distractor candidate).
The instance's `name` is the phrase ("green pepper"), or "object" for automatic masks.

Overlaps. Masks are taken by decreasing score; one overlapping an already taken mask by IoU above
DUPLICATE_IOU is a duplicate and dropped. The kept ones are painted largest first, so a pixel
belongs to the smallest mask that covers it (a pepper on a cutting board stays a pepper). Instances
left with fewer than MIN_AREA visible pixels are dropped; ids are 1..n by label (LABELS order),
then by decreasing area, as the embedded backend numbers them. Automatic (unprompted) masks larger
than MAX_AUTO_FRACTION of the frame are the table, floor or wall: background.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from shared.constants import LABELS
from shared.contracts import Instance

DUPLICATE_IOU = 0.8       # a mask overlapping a better one by more than this is the same object
MIN_AREA = 4              # px: smaller visible instances are dropped
MAX_AUTO_FRACTION = 0.4   # automatic masks over this fraction of the frame are background
BACKGROUND = "background"
KEYWORDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("robot", ("robot", "arm", "gripper", "hand", "end effector")),
    ("target", ("pepper",)),
    ("goal", ("pan", "pot")),
    ("support", ("cutting board", "board", "stove", "burner", "tray", "plate")),
    (BACKGROUND, ("table", "floor", "wall", "background", "counter")),
)


@dataclass
class Candidate:
    """One mask before conversion: mask H,W bool, score in [0,1], label (or BACKGROUND), name."""

    mask: np.ndarray
    score: float
    label: str
    name: str


def parse_prompts(prompts: list[str]) -> tuple[list[str], dict[str, str]]:
    """["target: red apple", "pan"] -> (phrases ["red apple", "pan"], explicit labels {"red apple": "target"})."""
    phrases, explicit = [], {}
    for prompt in prompts:
        for part in (p.strip() for p in prompt.split(".")):
            head, sep, tail = part.partition(":")
            if sep and head.strip().lower() in (*LABELS, BACKGROUND):
                part = tail.strip()
                explicit[part.lower()] = head.strip().lower()
            if part:
                phrases.append(part.lower())
    return phrases, explicit


def label_of(phrase: str, explicit: dict[str, str] | None = None) -> str:
    """A detector phrase -> one of LABELS or BACKGROUND (see the module doc)."""
    phrase = phrase.strip().lower()
    for known, label in (explicit or {}).items():
        if phrase == known or (phrase and phrase in known) or known in phrase:
            return label
    for label, words in KEYWORDS:
        if any(re.search(rf"\b{re.escape(w)}\b", phrase) for w in words):
            return label
    return "object"


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def to_contract(candidates: list[Candidate], shape: tuple[int, int]) -> tuple[np.ndarray, list[Instance]]:
    """candidates -> (id_map: H,W int32, instances with ids 1..n), overlaps resolved as the module doc says."""
    kept: list[Candidate] = []
    for cand in sorted(candidates, key=lambda c: -c.score):
        mask = np.asarray(cand.mask, bool)
        if cand.label == BACKGROUND or mask.shape != shape or mask.sum() < MIN_AREA:
            continue
        if any(_iou(mask, k.mask) > DUPLICATE_IOU for k in kept):
            continue
        kept.append(Candidate(mask, cand.score, cand.label, cand.name))
    scratch = np.zeros(shape, np.int32)
    order = sorted(range(len(kept)), key=lambda i: -int(kept[i].mask.sum()))
    for i in order:
        scratch[kept[i].mask] = i + 1
    areas = np.bincount(scratch.ravel(), minlength=len(kept) + 1)
    alive = [i for i in range(len(kept)) if areas[i + 1] >= MIN_AREA]
    alive.sort(key=lambda i: (LABELS.index(kept[i].label), -areas[i + 1]))
    remap = np.zeros(len(kept) + 1, np.int32)
    for new_id, i in enumerate(alive, start=1):
        remap[i + 1] = new_id
    id_map = remap[scratch]
    instances = []
    for new_id, i in enumerate(alive, start=1):
        ys, xs = np.nonzero(id_map == new_id)
        instances.append(Instance(
            id=new_id, label=kept[i].label, name=kept[i].name, score=float(np.clip(kept[i].score, 0.0, 1.0)),
            bbox=[int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1], area=int(len(xs))))
    return id_map, instances
