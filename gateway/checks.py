"""Checks that a stage's answer fits the request it was given, and the world.

A well-formed answer of the wrong shape (3 frames for 4 plans, a mask id the segmentation never
produced, a NaN depth) is as unusable as a 500; so is a finite but impossible one (depth of -5 m or
1e30 m, an instance whose area is not its pixels, a blank predicted frame, a verdict that contradicts
the request). Each raises `Implausible` (reason code "implausible", naming the stage) and the gateway
escalates. The bounds are settings (depth_min_m, depth_max_m, min_frame_std).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from shared.client import StageError
from shared.contracts import DistractorScore, Instance, VerifyResponse
from shared.tensors import Tensor, TensorDecodeError, expect_ids, expect_shape


class Implausible(StageError):
    """A stage's answer fits the contract but not the request or the world."""

    code = "implausible"


def inconsistent(stage: str, message: str) -> StageError:
    """A shape, dtype or count that does not fit the request (reason code stage_failed)."""
    return StageError(stage, f"answer inconsistent with the request: {message}")


def implausible(stage: str, message: str) -> Implausible:
    """Values that fit the shapes but not the world or the request (reason code implausible)."""
    return Implausible(stage, f"implausible answer: {message}")


def depth_range(stage: str, depth: np.ndarray, low: float, high: float) -> np.ndarray:
    """depth: N,H,W float32 metres, every value within [low, high]."""
    if depth.size and not (low <= float(depth.min()) and float(depth.max()) <= high):
        raise implausible(stage, f"depth spans {float(depth.min()):.3g}..{float(depth.max()):.3g} m, outside the "
                                  f"plausible {low:g}..{high:g} m")
    return depth


def frame_statistics(stage: str, frames: np.ndarray, field: str, min_std: float) -> np.ndarray:
    """frames: ...,H,W,3 uint8; no frame may be blank (pixel standard deviation below `min_std`)."""
    flat = frames.reshape(-1, frames.shape[-3] * frames.shape[-2] * frames.shape[-1])
    if len(flat):
        # from exact integer sums (no float64 copy of the frames: 40x faster than flat.std at K=32, T=32)
        n = flat.shape[1]
        mean = flat.sum(axis=1, dtype=np.int64) / n
        stds = np.sqrt(np.maximum(np.square(flat, dtype=np.uint16).sum(axis=1, dtype=np.int64) / n - mean * mean, 0.0))
        if (blank := np.flatnonzero(stds < min_std)).size:
            raise implausible(stage, f"{field}: {blank.size} of {len(flat)} frames are blank (std {stds[blank[0]]:.2f})")
    return frames


def _checked(stage: str, tensor: Tensor | None, field: str, check: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """A response tensor as numpy after `check` (a shared.tensors expect_*); missing or failing: inconsistent."""
    if tensor is None:
        raise inconsistent(stage, f"{field} is missing")
    try:
        return check(tensor.to_numpy(field))
    except TensorDecodeError as exc:
        raise inconsistent(stage, str(exc)) from None


def decode(stage: str, tensor: Tensor | None, field: str, shape: tuple, dtype: str) -> np.ndarray:
    """A response tensor as numpy, checked against `shape`/`dtype` (floats must be finite)."""
    array = _checked(stage, tensor, field, lambda a: expect_shape(a, field, shape, dtype))
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        raise implausible(stage, f"{field} has non-finite values")
    return array


def decode_ids(stage: str, tensor: Tensor | None, field: str, shape: tuple) -> np.ndarray:
    """A response's id maps (any of shared.tensors.ID_DTYPES) as int32, checked against `shape`."""
    return _checked(stage, tensor, field, lambda a: expect_ids(a, field, shape))


def instance_lists(stage: str, instances: list[list[Instance]], count: int, id_maps: np.ndarray) -> None:
    """`count` lists; ids appear once per list and every nonzero id of a map is listed."""
    if len(instances) != count:
        raise inconsistent(stage, f"instances has {len(instances)} lists for {count} images")
    for n, (listed, id_map) in enumerate(zip(instances, id_maps)):
        ids = [inst.id for inst in listed]
        if len(set(ids)) != len(ids):
            raise inconsistent(stage, f"instances[{n}] repeats an id: {ids}")
        counts = np.bincount(id_map.ravel().clip(0), minlength=max(ids, default=0) + 1)
        unlisted = set(np.flatnonzero(counts).tolist()) - set(ids) - {0}
        if unlisted or id_map.min(initial=0) < 0:
            raise inconsistent(stage, f"id_maps[{n}] has ids {sorted(unlisted)} that instances[{n}] does not list")
        height, width = id_map.shape
        for inst in listed:
            x0, y0, x1, y1 = inst.bbox
            if inst.area != counts[inst.id]:
                raise implausible(stage, f"instances[{n}] id {inst.id}: area {inst.area} but {counts[inst.id]} pixels")
            if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height) and inst.area:
                raise implausible(stage, f"instances[{n}] id {inst.id}: bbox {inst.bbox} outside the {width}x{height} frame")


def distractor_ids(stage: str, ids: list[int], instances: list[Instance],
                   scores: list[DistractorScore] | None = None) -> list[int]:
    """The flagged ids, each a segment of the observation; every score finite, flags agreeing with the ids."""
    known = {inst.id for inst in instances}
    for score in scores or []:
        if not math.isfinite(score.score) or score.id not in known:
            raise implausible(stage, f"distractor score {score.score} for id {score.id} of segments {sorted(known)}")
        if score.flagged and score.id not in ids:
            raise implausible(stage, f"id {score.id} is flagged but not among the distractor ids {ids}")
    unknown = sorted(set(ids) - known)
    if unknown:
        raise inconsistent(stage, f"distractor ids {unknown} are not segments of the observation ({sorted(known)})")
    return sorted(set(ids))


def distractor_groups(stage: str, groups: list[list[int]], ids: list[int]) -> list[list[int]]:
    """The stage's groups of flagged ids (pieces of one object) -> every flagged id in exactly one group (the
    ungrouped alone), ordered by their smallest id; a group naming an unflagged id, or an id twice, is inconsistent."""
    seen: list[int] = [i for g in groups for i in g]
    if len(seen) != len(set(seen)) or not set(seen) <= set(ids) or any(len(g) < 2 for g in groups):
        raise inconsistent(stage, f"groups {groups} are not disjoint groups of 2 or more of the flagged ids {ids}")
    return sorted([list(g) for g in groups] + [[i] for i in ids if i not in seen], key=min)


def union_box(boxes: list[list[int]]) -> list[int]:
    """[x0, y0, x1, y1] boxes -> the smallest box holding them all."""
    return [min(b[0] for b in boxes), min(b[1] for b in boxes), max(b[2] for b in boxes), max(b[3] for b in boxes)]


def verdicts(stage: str, answer: VerifyResponse, plans: int, steps: int) -> VerifyResponse:
    """One verdict per plan (indices 0..K-1), and `execute` only of a plan judged safe."""
    indices = sorted(v.index for v in answer.verdicts)
    if indices != list(range(plans)):
        raise inconsistent(stage, f"verdict indices {indices} for {plans} plans")
    for v in answer.verdicts:
        if v.unsafe_step is not None and not 1 <= v.unsafe_step <= steps:
            raise implausible(stage, f"plan {v.index}: unsafe_step {v.unsafe_step} outside 1..{steps}")
        if v.unsafe_step is not None and v.status == "safe":
            raise implausible(stage, f"plan {v.index}: judged safe with an unsafe step {v.unsafe_step}")
        if not math.isfinite(v.score):
            raise implausible(stage, f"plan {v.index}: score {v.score} is not finite")
    if answer.decision == "execute":
        chosen = next((v for v in answer.verdicts if v.index == answer.selected), None)
        if chosen is None or chosen.status != "safe":
            raise implausible(stage, f"execute of plan {answer.selected}, which is not a plan judged safe")
    selected = answer.selected if answer.decision == "execute" else None
    return answer.model_copy(update={"selected": selected, "verdicts": sorted(answer.verdicts, key=lambda v: v.index)})


def merge_regions(stage: str, answer, id_map: np.ndarray, instances: list[Instance]) -> tuple[np.ndarray, list[Instance]]:
    """A DistractorResponse's novel regions (new ids; over background or known instances' pixels, never over an
    `object` instance's) merged into the observation's segmentation -> (id_map H,W int32, instances); anything
    that does not fit is the stage's inconsistency."""
    if answer.regions is None:
        if answer.region_instances:
            raise inconsistent(stage, "region_instances without regions")
        return id_map, instances
    regions = decode_ids(stage, answer.regions, "regions", id_map.shape)
    added = {inst.id: inst for inst in answer.region_instances}
    taken = {inst.id for inst in instances}
    present = set(np.unique(regions[regions > 0]).tolist())
    if len(added) != len(answer.region_instances) or present != set(added) or set(added) & taken:
        raise inconsistent(stage, f"regions hold ids {sorted(present)}, region_instances {sorted(added)}, "
                                  f"the observation's segments {sorted(taken)}")
    objects = [inst.id for inst in instances if inst.label == "object"]
    if np.isin(id_map[regions > 0], objects).any():
        raise inconsistent(stage, "regions cover pixels of the observation's object instances")
    return np.where(regions > 0, regions, id_map).astype(np.int32), list(instances) + list(answer.region_instances)
