"""Flagged pieces that are one object are reported as one distractor (issue 14): grouping by contact and convexity,
the verifier's answer, and the gateway's check of it."""

from __future__ import annotations

import numpy as np
import pytest

from gateway import checks
from services.verifier.backends.geometric import GeometricBackend
from services.verifier.config import DistractorConfig
from services.verifier.grouping import group_flagged, group_pieces, solidity
from shared.client import StageError

CFG = DistractorConfig()


def _mask(*slices) -> np.ndarray:
    m = np.zeros((32, 32), bool)
    for ys, xs in slices:
        m[ys, xs] = True
    return m


def test_solidity_of_convex_and_notched_shapes():
    assert solidity(_mask((slice(4, 12), slice(4, 12)))) == pytest.approx(1.0)
    ell = _mask((slice(4, 20), slice(4, 8)), (slice(16, 20), slice(4, 20)))
    assert solidity(ell) < 0.7


def test_stripes_of_one_box_are_one_group():
    # a striped box: the segmentation gave three bands, the middle one read as background and proposed as a region
    bands = [_mask((slice(8, 12), slice(8, 20))), _mask((slice(12, 16), slice(8, 20))), _mask((slice(16, 20), slice(8, 20)))]
    assert group_pieces(bands, CFG.group_gap_px, CFG.group_solidity_drop) == [[0, 1, 2]]


def test_a_box_beside_a_thin_spoon_or_far_from_another_stays_apart():
    box = _mask((slice(10, 18), slice(10, 18)))
    spoon = _mask((slice(17, 19), slice(18, 30)))      # a thin handle touching the box's corner
    far = _mask((slice(24, 30), slice(2, 8)))
    assert sorted(group_pieces([box, spoon, far], CFG.group_gap_px, CFG.group_solidity_drop)) == [[0], [1], [2]]


def test_group_flagged_names_ids_largest_first_and_only_groups_of_two_or_more():
    id_map = np.zeros((32, 32), np.int32)
    id_map[10:12, 8:20] = 3          # small band (24 px, under group_max_piece_px)
    id_map[12:20, 8:20] = 9          # large band
    id_map[24:30, 24:30] = 5         # another object, apart
    assert group_flagged(id_map, [3, 5, 9], CFG.group_gap_px, CFG.group_solidity_drop) == [[9, 3]]
    assert GeometricBackend().group_distractors(id_map, [3, 5, 9]) == [[9, 3]]
    off = GeometricBackend(DistractorConfig(group_gap_px=0))
    assert off.group_distractors(id_map, [3, 5, 9]) == []


def test_gateway_reports_one_distractor_per_group_and_refuses_bad_groups():
    assert checks.distractor_groups("verifier", [[9, 3]], [3, 5, 9]) == [[9, 3], [5]]
    assert checks.distractor_groups("verifier", [], [3, 5]) == [[3], [5]]
    assert checks.union_box([[1, 2, 5, 6], [4, 0, 9, 3]]) == [1, 0, 9, 6]
    for bad in ([[3, 7]], [[3, 5], [5, 9]], [[3]]):    # an unflagged id, an id twice, a group of one
        with pytest.raises(StageError):
            checks.distractor_groups("verifier", bad, [3, 5, 9])


def test_two_large_solid_objects_side_by_side_stay_two():
    box, kettle = _mask((slice(4, 14), slice(4, 14))), _mask((slice(4, 14), slice(14, 22)))   # 100 and 80 px
    assert sorted(group_pieces([box, kettle], 1, CFG.group_solidity_drop, CFG.group_max_piece_px)) == [[0], [1]]
    assert group_pieces([box, kettle], 1, CFG.group_solidity_drop) == [[0, 1]]   # a rectangle together, without the cap


def test_config_refuses_a_negative_gap():
    with pytest.raises(ValueError, match="group_gap_px"):
        DistractorConfig(group_gap_px=-1)


def test_the_verifiers_answer_groups_a_box_split_in_two_segments():
    from services.verifier.serving import VerifierServing
    from shared.contracts import DistractorRequest
    from shared.tensors import encode_array
    from tests.verifier.test_persistence import BOX, TABLE, _instance, scene

    frame0, id_map, instances = scene()
    id_map[20:22, 24:40] = 8                      # the box's top band, a segment of its own (32 px)...
    id_map[20:22, 24:32] = 9                      # ...split again: 16 + 16 px
    instances += [_instance(8, "object", "object", id_map), _instance(9, "object", "object", id_map)]
    frame_k = frame0.copy()
    frame_k[20:34, 24:40] = TABLE                  # the whole box melted into the table
    answer = VerifierServing(GeometricBackend()).identify_distractors(DistractorRequest(
        frame0=encode_array(frame0), frame_k=encode_array(frame_k), id_map=encode_array(id_map), instances=instances, k=5))
    assert {BOX, 8, 9} <= set(answer.distractor_ids)
    assert answer.groups == [[BOX, 8, 9]] or answer.groups == [[BOX, 9, 8]]
