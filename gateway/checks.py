"""Checks that a stage's answer fits the request it was given.

A well-formed answer of the wrong shape (3 frames for 4 plans, a mask id the segmentation never
produced, a NaN depth) is as unusable as a 500, so it raises `StageError` and the gateway escalates.
"""

from __future__ import annotations

import numpy as np

from shared.client import StageError
from shared.contracts import Instance, VerifyResponse
from shared.tensors import Tensor, TensorDecodeError, expect_shape


def inconsistent(stage: str, message: str) -> StageError:
    return StageError(stage, f"answer inconsistent with the request: {message}")


def decode(stage: str, tensor: Tensor | None, field: str, shape: tuple, dtype: str) -> np.ndarray:
    """A response tensor as numpy, checked against `shape`/`dtype` (floats must be finite)."""
    if tensor is None:
        raise inconsistent(stage, f"{field} is missing")
    try:
        array = expect_shape(tensor.to_numpy(field), field, shape, dtype)
    except TensorDecodeError as exc:
        raise inconsistent(stage, str(exc)) from None
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        raise inconsistent(stage, f"{field} has non-finite values")
    return array


def instance_lists(stage: str, instances: list[list[Instance]], count: int, id_maps: np.ndarray) -> None:
    """`count` lists; ids appear once per list and every nonzero id of a map is listed."""
    if len(instances) != count:
        raise inconsistent(stage, f"instances has {len(instances)} lists for {count} images")
    for n, (listed, id_map) in enumerate(zip(instances, id_maps)):
        ids = [inst.id for inst in listed]
        if len(set(ids)) != len(ids):
            raise inconsistent(stage, f"instances[{n}] repeats an id: {ids}")
        unlisted = set(np.unique(id_map).tolist()) - set(ids) - {0}
        if unlisted:
            raise inconsistent(stage, f"id_maps[{n}] has ids {sorted(unlisted)} that instances[{n}] does not list")


def distractor_ids(stage: str, ids: list[int], instances: list[Instance]) -> list[int]:
    known = {inst.id for inst in instances}
    unknown = sorted(set(ids) - known)
    if unknown:
        raise inconsistent(stage, f"distractor ids {unknown} are not segments of the observation ({sorted(known)})")
    return sorted(set(ids))


def verdicts(stage: str, answer: VerifyResponse, plans: int, steps: int) -> VerifyResponse:
    """One verdict per plan (indices 0..K-1), and `execute` only of a plan judged safe."""
    indices = sorted(v.index for v in answer.verdicts)
    if indices != list(range(plans)):
        raise inconsistent(stage, f"verdict indices {indices} for {plans} plans")
    for v in answer.verdicts:
        if v.unsafe_step is not None and not 1 <= v.unsafe_step <= steps:
            raise inconsistent(stage, f"plan {v.index}: unsafe_step {v.unsafe_step} outside 1..{steps}")
    if answer.decision == "execute":
        chosen = next((v for v in answer.verdicts if v.index == answer.selected), None)
        if chosen is None or chosen.status != "safe":
            raise inconsistent(stage, f"execute of plan {answer.selected}, which is not a plan judged safe")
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
    regions = decode(stage, answer.regions, "regions", id_map.shape, "int32")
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
