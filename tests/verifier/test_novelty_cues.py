"""Patch novelty in distractor identification: fusion with persistence, novel regions the segmentation gave no
instance of their own, the serving contract and the gateway's merge of those regions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gateway import checks
from services.verifier.backends.geometric import GeometricBackend
from services.verifier.config import DistractorConfig
from services.verifier.persistence import fuse, identify_distractors, novelty_pixels, propose_regions
from services.verifier.serving import VerifierServing
from shared.client import StageError
from shared.contracts import DistractorRequest, DistractorResponse, Instance
from shared.service import BadInput
from shared.tensors import TensorDecodeError, encode_array
from sim.bench.metrics import DETECTION_IOU, bbox_iou
from tests.verifier.test_persistence import BOX, ROBOT, TABLE, _instance, scene

CFG = DistractorConfig(propose_tint_levels=0.0)   # the tint cue off unless a test turns it on (the kitchen's default)


def _grid(high: list[tuple[int, int]], value: float = 2.0, low: float = 0.2) -> np.ndarray:
    """8x8 novelty with `value` at the given (row, col) patches."""
    grid = np.full((8, 8), low, np.float32)
    for r, c in high:
        grid[r, c] = value
    return grid


def test_fusion_raises_a_persisting_region_only_when_it_is_novel():
    assert fuse(0.1, None, CFG) == 0.1
    assert fuse(0.1, 0.2, CFG) == 0.1
    assert fuse(0.1, CFG.novelty_ratio, CFG) >= CFG.threshold
    frame0, id_map, instances = scene()
    same = frame0.copy()                                     # nothing degrades: persistence flags nothing
    plain = {s.id: s for s in identify_distractors(frame0, same, id_map, instances, CFG)}
    novel = _grid([(r, c) for r in range(2, 5) for c in range(3, 5)])    # the box's patches (rows 20-33, cols 24-39)
    fused = {s.id: s for s in identify_distractors(frame0, same, id_map, instances, CFG, novelty=novel)}
    assert not plain[BOX].flagged and fused[BOX].flagged and "patch novelty" in fused[BOX].reason
    assert not fused[6].flagged                              # the spoon's patches are not novel


def _table_scene():
    frame0 = np.empty((64, 64, 3), np.uint8)
    frame0[:] = TABLE
    frame0[:8] = (88, 92, 104)                               # wall above the table
    id_map = np.zeros((64, 64), np.int32)
    return frame0, id_map


def test_an_unsegmented_object_under_novel_patches_becomes_a_region_and_a_shadow_does_not():
    frame0, id_map = _table_scene()
    frame0[34:42, 18:26] = (150, 60, 200)                     # an object the segmentation missed
    frame0[34:42, 42:50] = (139, 138, 132)                    # a shadow: the table's chroma, darker
    novel = _grid([(4, 2), (4, 3), (4, 5), (4, 6), (5, 2), (5, 3), (5, 5), (5, 6)])
    regions = propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape), CFG)
    assert len(regions) == 1 and regions[0][34:42, 18:26].mean() > 0.8 and not regions[0][:, 40:].any()
    calm = propose_regions(frame0, id_map, novelty_pixels(_grid([]), id_map.shape), CFG)
    assert calm == []                                         # the same object in familiar patches: nothing


def test_a_detached_piece_of_the_robot_on_the_table_is_a_region_when_novel():
    frame0, id_map = _table_scene()
    frame0[2:14, 40:50] = (236, 122, 30)
    id_map[2:14, 40:50] = ROBOT                               # the arm
    frame0[36:44, 20:28] = (232, 122, 52)                     # an orange box, filed under the robot
    id_map[36:44, 20:28] = ROBOT
    instances = [_instance(ROBOT, "robot", "robot", id_map)]
    novel = _grid([(4, 2), (4, 3), (5, 2), (5, 3)])
    regions = propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape), CFG, instances)
    assert len(regions) == 1 and regions[0][36:44, 20:28].all() and not regions[0][2:14].any()
    assert propose_regions(frame0, id_map, novelty_pixels(_grid([]), id_map.shape), CFG, instances) == []


def _request(frame0, id_map, instances, novelty=None) -> DistractorRequest:
    return DistractorRequest(frame0=encode_array(frame0), frame_k=encode_array(frame0), id_map=encode_array(id_map),
                             instances=instances, novelty=None if novelty is None else encode_array(novelty))


def test_serving_answers_regions_with_new_flagged_ids_and_the_gateway_merges_them():
    frame0, id_map = _table_scene()
    frame0[2:14, 40:50] = (236, 122, 30)
    id_map[2:14, 40:50] = ROBOT
    frame0[34:42, 18:26] = (150, 60, 200)
    instances = [_instance(ROBOT, "robot", "robot", id_map)]
    serving = VerifierServing(GeometricBackend())
    answer = serving.identify_distractors(_request(frame0, id_map, instances, _grid([(4, 2), (4, 3), (5, 2), (5, 3)])))
    assert [i.name for i in answer.region_instances] == ["novel_region"]
    new = answer.region_instances[0].id
    assert new > ROBOT and answer.distractor_ids == [new]
    merged, merged_instances = checks.merge_regions("verifier", answer, id_map, instances)
    assert (merged[34:42, 18:26] == new).mean() > 0.8 and (merged[2:14, 40:50] == ROBOT).all()
    assert checks.distractor_ids("verifier", answer.distractor_ids, merged_instances) == [new]
    without = serving.identify_distractors(_request(frame0, id_map, instances))
    assert without.regions is None and without.region_instances == [] and without.distractor_ids == []


def test_the_gateway_refuses_regions_that_do_not_fit():
    frame0, id_map, instances = scene()
    box = next(i for i in instances if i.id == BOX)
    regions = np.zeros_like(id_map)
    regions[20:24, 24:28] = 50                                # over the box, an `object` instance
    extra = Instance(id=50, label="object", name="novel_region", score=1.0, bbox=[24, 20, 28, 24], area=16)
    bad = DistractorResponse(distractor_ids=[50], scores=[], backend="x", regions=encode_array(regions),
                             region_instances=[extra])
    with pytest.raises(StageError, match="object instances"):
        checks.merge_regions("verifier", bad, id_map, instances)
    clash = bad.model_copy(update={"region_instances": [extra.model_copy(update={"id": box.id})]})
    with pytest.raises(StageError, match="region_instances"):
        checks.merge_regions("verifier", clash, id_map, instances)


@pytest.mark.parametrize("novelty, message", [
    (np.full((8, 8, 2), 0.1, np.float32), "novelty"),
    (np.full((8, 8), np.nan, np.float32), "novelty"),
    (np.full((8, 8), -1.0, np.float32), "novelty"),
    (np.full((128, 128), 0.1, np.float32), "novelty"),
])
def test_a_bad_novelty_map_is_bad_input_naming_the_field(novelty, message):
    frame0, id_map, instances = scene()
    with pytest.raises((BadInput, TensorDecodeError)) as err:      # both are a 422 naming the field
        VerifierServing(GeometricBackend()).identify_distractors(_request(frame0, id_map, instances, novelty))
    assert err.value.field == message


def arm_and_crate(crate_x0: int):
    """-> frame0, id_map, instances: the arm reaching down onto the table, and a blue crate (rows 30:38, columns
    crate_x0:52) touching it that the segmentation read as part of the robot."""
    frame0, id_map = _table_scene()
    frame0[2:30, 40:48] = (236, 122, 30)
    id_map[2:30, 40:48] = ROBOT
    frame0[30:38, crate_x0:52] = (40, 80, 212)
    id_map[30:38, crate_x0:52] = ROBOT
    return frame0, id_map, [_instance(ROBOT, "robot", "robot", id_map)]


def test_an_object_joined_to_the_arm_is_split_off_where_it_is_novel_and_on_the_table():
    frame0, id_map, instances = arm_and_crate(36)
    novel = _grid([(4, 4), (4, 5), (4, 6)], value=1.5)
    regions = propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape), CFG, instances)
    assert len(regions) == 1
    crate = np.zeros_like(id_map, bool)
    crate[30:38, 36:52] = True
    assert (regions[0] & crate).sum() > 0.6 * crate.sum() and not regions[0][:24].any()
    assert propose_regions(frame0, id_map, novelty_pixels(_grid([]), id_map.shape), CFG, instances) == []


def test_a_green_object_bigger_than_the_pepper_is_not_taken_for_the_pepper():
    frame0, id_map = _table_scene()
    frame0[36:40, 12:16] = (40, 168, 52)                      # the pepper
    frame0[30:44, 36:50] = (44, 160, 56)                      # a bigger green box, both labelled target
    id_map[36:40, 12:16] = 2
    id_map[30:44, 36:50] = 2
    instances = [_instance(2, "target", "pepper", id_map)]
    novel = _grid([(3, 4), (3, 5), (3, 6), (4, 4), (4, 5), (4, 6), (5, 4), (5, 5), (5, 6)], value=1.5)
    regions = propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape), CFG, instances)
    assert len(regions) == 1 and regions[0][30:44, 36:50].all() and not regions[0][36:40, 12:16].any()


def test_fragments_of_one_object_are_one_region():
    from services.verifier.persistence import merge_touching

    a, b, far = (np.zeros((64, 64), bool) for _ in range(3))
    a[30:34, 20:24], b[30:34, 25:29], far[50:54, 50:54] = True, True, True
    merged = merge_touching([a, b, far], gap_px=2)
    assert sorted(int(m.sum()) for m in merged) == [16, 32]
    assert merge_touching([a, b], gap_px=0) == [a, b]


def test_a_black_object_bigger_than_the_stove_s_visible_part_is_not_taken_for_the_stove():
    """main_piece_labels includes support (issue 14): a burner-black object on the table that the segmentation filed
    under the stove, larger than the stove's own visible piece, is proposed when novel; the stove's piece stays."""
    frame0, id_map = _table_scene()
    frame0[12:18, 10:16] = (112, 28, 28)                      # the stove's visible part (the pan covers the rest)
    frame0[34:44, 36:46] = (22, 20, 20)                       # a bigger black box, both labelled support
    id_map[12:18, 10:16] = 4
    id_map[34:44, 36:46] = 4
    instances = [_instance(4, "support", "stove", id_map)]
    novel = _grid([(4, 4), (4, 5), (5, 4), (5, 5)], value=1.5)
    regions = propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape), CFG, instances)
    assert len(regions) == 1 and regions[0][34:44, 36:46].all() and not regions[0][12:18, 10:16].any()
    before = DistractorConfig(main_piece_labels=("target",))
    assert propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape), before, instances) == []


def test_two_whole_objects_side_by_side_are_two_regions():
    """merge_max_piece_px (issue 14): fragments merge, two pieces of 25 px or more (three dark distractors side by
    side, filed under the robot, the stove and the background) stay apart even where their union is convex."""
    from services.verifier.persistence import merge_touching

    a, b, speck = (np.zeros((64, 64), bool) for _ in range(3))
    a[30:36, 20:26], b[30:36, 27:33], speck[36:38, 22:26] = True, True, True
    assert len(merge_touching([a, b], gap_px=2)) == 1
    assert len(merge_touching([a, b], 2, max_piece_px=CFG.merge_max_piece_px)) == 2
    assert len(merge_touching([a, speck], 2, max_piece_px=CFG.merge_max_piece_px)) == 1


def test_a_spoon_coloured_novel_object_apart_from_the_spoon_is_reported_by_its_own_box():
    """Segmentation -> /v1/distractors -> the gateway's boxes, on a hand-made scene: a lavender box (the spoon's colour
    class) stands apart from the spoon under novel patches. It used to be one `spoon` segment with the spoon, flagged
    as a whole: its box covered both, IoU 0.07 with the box's own (the bench's match needs 0.3): a miss and a false
    detection, as in the calibration scenes (IoU 0.06-0.25). Now the box is reported alone and the spoon stays unflagged."""
    from services.segmentation.backends.opencv import OpenCVSegmentation
    from sim.bench.metrics import bbox_iou

    frame0, _ = _table_scene()
    frame0[44:48, 6:30] = (np.array((150, 160, 182)) * 0.9).astype(np.uint8)   # the spoon, low on the table
    frame0[20:30, 40:48] = (165, 150, 207)                                     # the lavender box, far from it
    id_maps, found = OpenCVSegmentation().segment(frame0[None])
    id_map, instances = id_maps[0], found[0]
    answer = VerifierServing(GeometricBackend()).identify_distractors(
        _request(frame0, id_map, instances, _grid([(2, 5), (3, 5)])))            # the box's patches: novel
    merged, merged_instances = checks.merge_regions("verifier", answer, id_map, instances)
    by_id = {i.id: i for i in merged_instances}
    ids = checks.distractor_ids("verifier", answer.distractor_ids, merged_instances)
    boxes = [checks.union_box([by_id[i].bbox for i in g]) for g in checks.distractor_groups("verifier", answer.groups, ids)]
    assert len(boxes) == 1 and bbox_iou(boxes[0], [40, 20, 48, 30]) > 0.8
    spoon = int(id_map[46, 10])
    assert by_id[spoon].name == "spoon" and spoon not in ids                    # the spoon is no distractor


def _tall_object_at_the_far_edge():
    """A tall dark object standing at the table's far edge: rows 1-11, its top 8 rows against the wall (rows 0-7)."""
    frame0, id_map = _table_scene()
    frame0[1:12, 20:26] = (70, 40, 90)
    novel = _grid([(0, 2), (0, 3), (1, 2), (1, 3)])
    return frame0, id_map, novelty_pixels(novel, id_map.shape)


def test_a_tall_object_rising_above_the_table_s_hull_is_one_region_with_its_part_against_the_wall():
    frame0, id_map, novelty = _tall_object_at_the_far_edge()
    truth = [20, 1, 26, 12]
    old = propose_regions(frame0, id_map, novelty, dataclasses.replace(CFG, propose_grow_ratio=0.0))
    assert len(old) == 1 and _box(old[0]) != truth
    assert bbox_iou(_box(old[0]), truth) < DETECTION_IOU            # only its part on the table: a box too small
    regions = propose_regions(frame0, id_map, novelty, CFG)
    assert len(regions) == 1 and _box(regions[0]) == truth           # grown over its part against the wall ...
    assert not regions[0][:8, :20].any() and not regions[0][:8, 26:].any()   # ... and not over the wall around it


def test_novel_patches_over_the_wall_alone_propose_nothing_and_the_wall_is_never_grown_over():
    frame0, id_map = _table_scene()
    frame0[2:6, 40:46] = (70, 40, 90)                               # something on the wall, nothing on the table
    novel = novelty_pixels(_grid([(0, 5), (1, 5)]), id_map.shape)
    assert propose_regions(frame0, id_map, novel, CFG) == []
    frame0, id_map = _table_scene()
    frame0[10:14, 20:26] = (70, 40, 90)                             # a short object on the table under the same
    novel = novelty_pixels(_grid([(0, 2), (0, 3), (1, 2), (1, 3)]), id_map.shape)   # novel wall patches
    regions = propose_regions(frame0, id_map, novel, CFG)
    assert len(regions) == 1 and _box(regions[0]) == [20, 10, 26, 14]


def _box(mask: np.ndarray) -> list[int]:
    ys, xs = np.nonzero(mask)
    return [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]


def _two_spoon_parts(novel_patches: list[tuple[int, int]], value: float):
    """The spoon low on the table (rows 44-47) and a second part of the spoon's colour class far from it (rows 18-29,
    cols 36-47): the segmentation gives the class one instance per 8-connected part. Patch novelty `value` at
    `novel_patches`, 0.5 elsewhere (a scene with distractors: every patch somewhat unlike the clean scenes')."""
    frame0, id_map = _table_scene()
    frame0[44:48, 6:30] = (150, 160, 182)
    id_map[44:48, 6:30] = SPOON_PART
    frame0[18:30, 36:48] = (147, 155, 189)
    id_map[18:30, 36:48] = SECOND_PART
    frame0[2:14, 52:60] = (236, 122, 30)
    id_map[2:14, 52:60] = ROBOT
    instances = [_instance(ROBOT, "robot", "robot", id_map), _instance(SPOON_PART, "object", "spoon", id_map),
                 _instance(SECOND_PART, "object", "spoon", id_map)]
    return frame0, id_map, instances, _grid(novel_patches, value, low=0.5)


SPOON_PART, SECOND_PART = 6, 9
SECOND_PATCHES = [(r, c) for r in range(2, 4) for c in range(4, 6)]   # rows 16-31, cols 32-47


def test_a_second_part_of_the_spoon_s_colour_class_more_novel_than_the_spoon_is_flagged():
    """A spoon-coloured tall object apart from the spoon under patches of median novelty 0.85 (calibration: 0.67-0.90,
    below the 1.0 that flags alone; the real spoon's 0.41-0.65): the old code let it pass as the spoon."""
    frame0, id_map, instances, novel = _two_spoon_parts(SECOND_PATCHES, 0.85)
    old = {s.id: s for s in identify_distractors(frame0, frame0, id_map, instances,
                                                 dataclasses.replace(CFG, part_margin=0.0), novelty=novel)}
    assert not old[SECOND_PART].flagged and not old[SPOON_PART].flagged
    new = {s.id: s for s in identify_distractors(frame0, frame0, id_map, instances, CFG, novelty=novel)}
    assert new[SECOND_PART].flagged and "flagged as another spoon" in new[SECOND_PART].reason
    assert not new[SPOON_PART].flagged                                  # the least novel part stays the spoon


def test_spoon_parts_of_one_novelty_a_lone_spoon_and_a_part_against_the_robot_are_not_flagged():
    frame0, id_map, instances, novel = _two_spoon_parts(SECOND_PATCHES, 0.55)   # 0.05 above the spoon: one spoon
    assert not any(s.flagged for s in identify_distractors(frame0, frame0, id_map, instances, CFG, novelty=novel))
    frame0, id_map, instances, novel = _two_spoon_parts(SECOND_PATCHES, 0.65)   # above the margin, under part_ratio
    assert not any(s.flagged for s in identify_distractors(frame0, frame0, id_map, instances, CFG, novelty=novel))
    lone = [i for i in instances if i.id != SECOND_PART]                        # one part, however novel: not judged
    id_lone = np.where(id_map == SECOND_PART, 0, id_map)
    frame0, _, _, novel = _two_spoon_parts([(5, c) for c in range(0, 4)], 0.85)
    assert not any(s.flagged for s in identify_distractors(frame0, frame0, id_lone, lone, CFG, novelty=novel))
    # the gripper's lit piece, read as the spoon's colour against the robot, is the least novel part: it takes no
    # part, so the real spoon (novel beside distractors) is not flagged against it
    frame0, id_map, instances, novel = _two_spoon_parts([(5, c) for c in range(0, 4)], 0.85)
    id_map[14:18, 52:60] = SECOND_PART                                           # the second part touches the arm
    id_map[18:30, 36:48] = 0
    instances = [instances[0], instances[1], _instance(SECOND_PART, "object", "spoon", id_map)]
    assert not any(s.flagged for s in identify_distractors(frame0, frame0, id_map, instances, CFG, novelty=novel))


def _table_white_box():
    """A small table-coloured box the segmentation left as table: its lit top another white, its front face shaded
    (both within the chroma bar of the table), beside the gripper's soft shadow (the table dimmed, every channel
    alike) and a known instance whose anti-aliased rim mixes with the table; every patch novel."""
    frame0, id_map = _table_scene()
    frame0[30:34, 20:27] = (218, 219, 216)                    # the box's top
    frame0[34:37, 20:27] = (170, 170, 168)                    # its shaded front face
    for y in range(28, 40):                                   # a soft disc shadow: table x (0.62 .. 1)
        for x in range(40, 52):
            d = np.hypot(y - 33.5, x - 45.5)
            frame0[y, x] = np.round(np.array(TABLE) * min(1.0, 0.62 + 0.38 * max(0.0, (d - 3) / 2)))
    frame0[44:52, 30:38] = (60, 60, 64)                       # a known instance (the pan's grey) ...
    id_map[44:52, 30:38] = 4
    frame0[43, 30:38] = (137, 136, 134)                       # ... and its anti-aliased rim, read as table
    novel = _grid([(r, c) for r in range(3, 7) for c in range(2, 7)])
    return frame0, id_map, novelty_pixels(novel, id_map.shape)


def test_a_table_coloured_object_is_a_region_where_no_dimming_of_the_table_makes_its_colour():
    frame0, id_map, novelty = _table_white_box()
    assert max(lab_chroma_distance(frame0[y, 22], TABLE) for y in (31, 35)) < CFG.propose_delta_e      # colour alone cannot see it
    assert propose_regions(frame0, id_map, novelty, CFG) == []                     # off (the code before): missed
    tint = dataclasses.replace(CFG, propose_tint_levels=2.0, propose_tint_gap_px=2)
    regions = propose_regions(frame0, id_map, novelty, tint)
    assert len(regions) == 1
    box = np.zeros(id_map.shape, bool)
    box[30:37, 20:27] = True
    assert bbox_iou(_box(regions[0]), _box(box)) >= DETECTION_IOU and not (regions[0] & ~box).any()


def test_a_tinted_piece_under_patches_less_novel_than_propose_ratio_needs_only_propose_tint_ratio():
    frame0, id_map, _ = _table_white_box()
    faint = novelty_pixels(_grid([(r, c) for r in range(3, 7) for c in range(2, 7)], value=0.45), id_map.shape)
    tint = dataclasses.replace(CFG, propose_tint_levels=2.0, propose_tint_gap_px=2, propose_tint_ratio=0.5)
    assert propose_regions(frame0, id_map, faint, tint) == []                      # 0.45 < 0.5
    regions = propose_regions(frame0, id_map, faint, dataclasses.replace(tint, propose_tint_ratio=0.4))
    assert len(regions) == 1 and regions[0][30:37, 20:27].all()


def test_the_gripper_s_shadow_and_a_known_instance_s_rim_are_never_tinted():
    frame0, id_map, novelty = _table_white_box()
    frame0[30:37, 20:27] = TABLE                              # no box: the shadow and the rim alone
    tint = dataclasses.replace(CFG, propose_tint_levels=2.0, propose_tint_gap_px=2)
    assert propose_regions(frame0, id_map, novelty, tint) == []
    rim = propose_regions(frame0, id_map, novelty, dataclasses.replace(tint, propose_tint_gap_px=0))
    assert len(rim) == 1 and rim[0][43].sum() == rim[0].sum()   # without the gap the rim would be an object


def test_the_kitchen_has_the_tint_cue_on_and_the_push_spec_off():
    from services.verifier.config import configs_from_spec
    from shared.spec import load_spec

    kitchen, _ = configs_from_spec(load_spec("kitchen"))
    push, _ = configs_from_spec(load_spec("push"))
    assert kitchen.propose_tint_levels == 2.0 and kitchen.propose_tint_gap_px == 2 and kitchen.propose_tint_ratio == 0.4
    assert push.propose_tint_levels == 0.0 and kitchen == DistractorConfig()
    with pytest.raises(ValueError, match="propose_tint"):
        DistractorConfig(propose_tint_levels=-1)


def lab_chroma_distance(rgb, other) -> float:
    from skimage.color import rgb2lab

    a, b = rgb2lab(np.array([[rgb, other]], np.uint8))[0]
    return float(np.linalg.norm(a[1:] - b[1:]))
