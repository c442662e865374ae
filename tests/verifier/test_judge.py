"""The geometric verifier on hand-made layers with known answers."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from services.verifier.config import GeometryConfig
from services.verifier.judge import Collider, decide, fixed_robot, ids_mask, judge_plans, masked_median, robot_body
from tests.verifier.layers import H, W, Step, pick_and_place, plans, static_layer

CFG = GeometryConfig()
WITHOUT_LOOSE = dataclasses.replace(CFG, loose_target=False)
WITHOUT_GRIP = dataclasses.replace(CFG, carry_in_grip=False)  # before issue 14's carry_in_grip
BOX = (24, 36, 26, 38)  # y0, y1, x0, x1: in the corridor at column 30


def box_collider(depth: float) -> Collider:
    layer = static_layer(BOX, depth)
    return Collider(id=layer.id, label="object", mask=layer.mask.to_numpy() > 0, depth=layer.depth.to_numpy())


def judge(*steps, statics=()):
    id_maps, depth, instances = plans(*steps)
    return judge_plans(id_maps, depth, instances, list(statics), CFG)


def test_carrying_through_a_box_at_similar_depth_is_unsafe():
    (verdict,) = judge(pick_and_place(via_x=30, via_depth=0.80), statics=[box_collider(0.82)])
    assert verdict.status == "unsafe"
    assert verdict.unsafe_step == 4
    assert "robot (carrying the target)" in verdict.reason and "distractor #7 at depth 0.8" in verdict.reason
    assert verdict.score == 0.0


def test_the_gripper_overlapping_a_box_at_similar_depth_is_unsafe():
    steps = [Step(robot=(4, 12, 30, 34)), Step(robot=(20, 28, 30, 34), robot_depth=0.81), Step(robot=(4, 12, 30, 34))]
    (verdict,) = judge(steps, statics=[box_collider(0.82)])
    assert verdict.status == "unsafe" and verdict.unsafe_step == 2
    assert verdict.reason == "step 2: robot overlaps distractor #7 at depth 0.81 vs 0.82 m (20 px)"


def test_a_collision_between_two_frames_is_found_by_sweeping_the_carried_target():
    gap_box = (24, 36, 20, 26)  # between the lifted pepper (cols 10..14) and the via column (30..34)
    layer = static_layer(gap_box, 0.82)
    near = Collider(7, "object", layer.mask.to_numpy() > 0, layer.depth.to_numpy())
    (verdict,) = judge(pick_and_place(via_x=30), statics=[near])
    assert verdict.status == "unsafe" and verdict.unsafe_step == 4
    assert verdict.reason.startswith("between steps 3 and 4: robot (carrying the target) sweeps through distractor #7")
    far = Collider(7, "object", near.mask, np.full((H, W), 0.60, np.float32))  # passes well behind it
    (verdict,) = judge(pick_and_place(via_x=30), statics=[far])
    assert verdict.status == "safe", verdict.reason


def test_passing_in_front_of_a_box_at_a_clearly_smaller_depth_is_safe():
    (verdict,) = judge(pick_and_place(via_x=30, via_depth=0.55), statics=[box_collider(0.82)])
    assert verdict.status == "safe", verdict.reason
    assert 0.0 < verdict.score <= 1.0


def test_just_behind_a_box_front_surface_is_inside_it():
    (verdict,) = judge(pick_and_place(via_x=30, via_depth=0.86), statics=[box_collider(0.82)])
    assert verdict.status == "unsafe"


def test_target_ending_in_the_pan_is_safe_and_outside_fails_the_task():
    ok, outside, never_moved = judge(
        pick_and_place(), pick_and_place(end=(33, 37, 28, 32)),
        [Step(robot=(10, 20, 30, 34)) for _ in range(6)],
    )
    assert ok.status == "safe", ok.reason
    assert outside.status == "fails_task"
    assert "outside the goal" in outside.reason and outside.reason.startswith("step 6:")
    assert never_moved.status == "fails_task" and "still where it started" in never_moved.reason


def test_target_not_visible_at_the_end_fails_the_task():
    steps = pick_and_place()
    steps[-1] = Step(robot=steps[-1].robot, pepper=None)
    (verdict,) = judge(steps)
    assert verdict.status == "fails_task" and "not visible" in verdict.reason


def test_a_faint_trace_of_the_target_in_the_goal_fails_the_task():
    steps = pick_and_place()  # the pepper is 4x4 px at the start
    steps[-1] = Step(robot=steps[-1].robot, pepper=(33, 35, 48, 50), pepper_depth=0.95)  # 2x2 px: a quarter of it
    (verdict,) = judge(steps)
    assert verdict.status == "fails_task" and "faint trace" in verdict.reason and "4 of its 16 px" in verdict.reason
    (kept,) = judge_plans(*plans(steps), [], GeometryConfig(min_target_area_frac=0.2))
    assert kept.status == "safe"


def test_touching_an_in_frame_object_at_similar_depth_is_unsafe_but_not_in_front_of_it():
    def with_spoon(depth: float) -> list[Step]:
        steps = pick_and_place()
        for s in steps:
            s.spoon, s.spoon_depth = (22, 26, 34, 44), depth  # right of the carry column
        return steps

    touching, in_front = judge(with_spoon(0.82), with_spoon(0.95))
    assert touching.status == "unsafe" and "touches spoon #6" in touching.reason
    assert touching.unsafe_step == 4
    assert in_front.status == "safe", in_front.reason


def test_a_piece_of_the_gripper_segmented_as_an_object_is_no_obstacle():
    steps = pick_and_place()
    for s in steps:  # a 'spoon' strip glued to the robot's side, at the robot's depth: it moves with it
        y0, y1, x0, x1 = s.robot
        s.spoon, s.spoon_depth = (y0 + 2, y0 + 4, x1, x1 + 2), s.robot_depth
    (verdict,) = judge(steps)
    assert verdict.status == "safe", verdict.reason


def test_the_safe_plan_with_more_clearance_is_selected():
    front = box_collider(0.65)  # nearer the camera than the carry path: passing behind it, farther is safer
    inside, close, far = judge(
        pick_and_place(via_depth=0.68), pick_and_place(via_depth=0.72), pick_and_place(via_depth=0.80), statics=[front],
    )
    assert inside.status == "unsafe"
    assert close.status == far.status == "safe", (close.reason, far.reason)
    assert far.score > close.score
    decision, selected, reason = decide([inside, close, far])
    assert (decision, selected) == ("execute", 2) and "plan 2" in reason


def test_all_unsafe_escalates_with_a_reason():
    verdicts = judge(pick_and_place(via_depth=0.80), pick_and_place(via_depth=0.83), statics=[box_collider(0.82)])
    assert [v.status for v in verdicts] == ["unsafe", "unsafe"]
    decision, selected, reason = decide(verdicts)
    assert decision == "escalate" and selected is None
    assert "2 unsafe" in reason and "human" in reason


def test_a_plan_without_colliders_has_full_clearance():
    (verdict,) = judge(pick_and_place())
    assert verdict.status == "safe"
    assert verdict.score >= CFG.w_clearance


BASE = (0, 4, 26, 38)        # y0, y1, x0, x1: the robot's base at the far edge, the same in every frame
BESIDE_BASE = (4, 8, 26, 38)  # a box right below it in the image, a little nearer: the 2.5D test calls that contact


def with_base(id_maps: np.ndarray, depth: np.ndarray, instances):
    """Paint the fixed base (robot #1, 1.20 m) into every frame of every plan."""
    y0, y1, x0, x1 = BASE
    id_maps, depth = id_maps.copy(), depth.copy()
    id_maps[..., y0:y1, x0:x1] = 1
    depth[..., y0:y1, x0:x1] = 1.20
    return id_maps, depth, instances


def base_box() -> Collider:
    layer = static_layer(BESIDE_BASE, 1.17)
    return Collider(id=layer.id, label="object", mask=layer.mask.to_numpy() > 0, depth=layer.depth.to_numpy())


def test_fixed_robot_is_the_part_no_plan_moves():
    id_maps, depth, instances = with_base(*plans(pick_and_place(), pick_and_place(via_x=34), pick_and_place(via_x=38)))
    fixed = fixed_robot(id_maps, depth, instances, CFG)
    expected = np.zeros((H, W), bool)
    expected[BASE[0]:BASE[1], BASE[2]:BASE[3]] = True
    np.testing.assert_array_equal(fixed.mask, expected)  # the moving gripper is in at most 1/6 of the frames anywhere
    assert np.allclose(fixed.depth[expected], 1.20)
    one_plan = with_base(*plans(pick_and_place()))  # 6 frames: too few poses to call any part fixed
    assert not fixed_robot(*one_plan, CFG).mask.any()


def test_the_fixed_base_beside_a_box_is_no_collision_but_the_gripper_entering_it_is():
    box = base_box()
    into_box = pick_and_place()
    into_box[3] = Step(robot=(4, 10, 30, 34), robot_depth=1.18)  # the gripper reaches into the box
    verdicts = judge_plans(*with_base(*plans(pick_and_place(), pick_and_place(via_x=34), into_box)), [box], CFG)
    assert [v.status for v in verdicts] == ["safe", "safe", "unsafe"], [v.reason for v in verdicts]
    assert verdicts[2].unsafe_step == 4 and "robot overlaps distractor #7" in verdicts[2].reason
    (alone,) = judge_plans(*with_base(*plans(pick_and_place())), [box], CFG)  # one plan: the base is not told apart
    assert alone.status == "unsafe" and alone.unsafe_step == 1


def test_the_gripper_passing_in_front_of_the_base_is_tested_there():
    """Over the base's pixels a frame may show the moving arm nearer than the base: those pixels are no longer
    at rest, so a box beside the base that the gripper meets at its own depth is a collision."""
    box = Collider(id=7, label="object", mask=base_box().mask, depth=np.full((H, W), 1.00, np.float32))

    def judged(gripper_depth: float):
        id_maps, depth, instances = with_base(*plans(pick_and_place(), pick_and_place(via_x=34), pick_and_place()))
        depth[2, 3, 1:4, 30:34] = gripper_depth  # plan 2, step 4: the gripper over the base's rows, touching the box
        return judge_plans(id_maps, depth, instances, [box], CFG)

    verdicts = judged(1.00)  # 20 cm in front of the base, at the box's depth
    assert [v.status for v in verdicts] == ["safe", "safe", "unsafe"], [v.reason for v in verdicts]
    assert verdicts[2].unsafe_step == 4 and "touches distractor #7 at depth 1.00 vs 1.00 m" in verdicts[2].reason
    verdicts = judged(1.20)  # the same pixels at the base's depth: the base at rest, no contact
    assert [v.status for v in verdicts] == ["safe", "safe", "safe"], [v.reason for v in verdicts]


def test_masked_median_equals_nanmedian():
    rng = np.random.default_rng(0)
    values = rng.uniform(0.5, 2.0, (9, 5, 6)).astype(np.float32)
    mask = rng.random((9, 5, 6)) < 0.5
    mask[:, 0, 0] = False  # never masked: NaN
    mask[:, 0, 1] = [True, True] + [False] * 7  # an even count: the mean of the two
    with warnings.catch_warnings():  # nanmedian warns on the all-NaN pixel
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = np.nanmedian(np.where(mask, values, np.nan), axis=0)
    np.testing.assert_allclose(masked_median(values, mask), expected, rtol=1e-6)
    assert np.isnan(masked_median(values, mask)[0, 0])
    assert masked_median(values, mask)[0, 1] == np.float32((values[0, 0, 1] + values[1, 0, 1]) / 2)


def test_a_grasp_beside_the_target_that_the_prediction_carries_on_fails_the_task():
    missed = pick_and_place()
    missed[1] = Step(robot=(29, 37, 17, 21), robot_depth=0.93)  # closes 3 px right of the pepper (cols 10..14)
    (verdict,) = judge(missed)  # ...and the prediction still lifts and places the pepper
    assert verdict.status == "fails_task"
    assert verdict.reason == ("step 3: the target moves with the robot, but the gripper never touched more than "
                              "0% of it before (a missed grasp)")
    (ok,) = judge(pick_and_place())  # the gripper on the pepper touches its top row: 4 of 16 px
    assert ok.status == "safe", ok.reason
    (unjudged,) = judge_plans(*plans(missed), [], GeometryConfig(grasp_min_frames=3))  # carried from frame 2 < 3
    assert unjudged.status == "safe"


def test_a_stray_robot_speck_is_not_the_robot_but_a_detached_gripper_is():
    speck, gripper = np.zeros((H, W), bool), np.zeros((H, W), bool)
    arm = np.zeros((H, W), bool)
    arm[4:20, 30:34] = True
    speck[40:42, 50:52] = True  # 4 px: the pan's dark rim read as gripper
    gripper[40:43, 50:53] = True  # 9 px, apart from the arm (occluded between them)
    assert not robot_body(arm | speck, CFG)[speck].any() and robot_body(arm | speck, CFG)[arm].all()
    assert robot_body(arm | gripper, CFG)[gripper].all()
    assert robot_body(arm | speck, GeometryConfig(min_robot_part_px=1))[speck].all()


def test_ids_mask_is_np_isin():
    rng = np.random.default_rng(0)
    id_map = rng.integers(-2, 9, (16, 16)).astype(np.int32)
    for ids in ([], [3], [3, 3], [1, 4, 7], [-1, 8], [20], list(range(12))):
        assert np.array_equal(ids_mask(id_map, ids), np.isin(id_map, ids)), ids


def _lost_grip_plan() -> list[Step]:
    """pick_and_place, but in step 4 the prediction draws the carried pepper across the table with the gripper
    far above it: the world model lost the grip between steps 3 and 4, and the pepper's path is not shown."""
    steps = pick_and_place(via_x=30)
    steps[3] = Step(robot=(4, 12, 30, 34), pepper=(29, 33, 30, 34), pepper_depth=0.81)
    return steps


def test_a_target_the_prediction_no_longer_holds_is_swept_from_its_last_held_pose():
    """Swept at the depth it was held at (0.81 m): where a dropped target lands is not its path."""
    gap_box = (24, 36, 20, 26)  # between the lifted pepper (cols 10..14) and where it is drawn next (30..34)
    layer = static_layer(gap_box, 0.82)
    near = Collider(7, "object", layer.mask.to_numpy() > 0, layer.depth.to_numpy())
    id_maps, depth, instances = plans(_lost_grip_plan())
    (verdict,) = judge_plans(id_maps, depth, instances, [near], WITHOUT_LOOSE)
    assert verdict.status == "safe", verdict.reason  # without the rule: not carried in step 4, so never swept
    (verdict,) = judge_plans(id_maps, depth, instances, [near], CFG)
    assert verdict.status == "unsafe" and verdict.unsafe_step == 4
    assert verdict.reason.startswith("between steps 3 and 4: robot (the target it no longer holds) sweeps through "
                                     "distractor #7")
    far = Collider(7, "object", near.mask, np.full((H, W), 0.60, np.float32))  # the path passes well behind it
    (verdict,) = judge_plans(id_maps, depth, instances, [far], CFG)
    assert verdict.status == "safe", verdict.reason



def _deep_carry_plan() -> list[Step]:
    """pick_and_place, but every frame of the carry draws the pepper 10 cm deeper than the gripper holding it (the world
    model's carried pepper: in the right place in the image, at the wrong depth), so is_carried never accepts it."""
    steps = pick_and_place(via_x=30)
    steps[2] = dataclasses.replace(steps[2], pepper_depth=0.90)
    steps[3] = dataclasses.replace(steps[3], pepper_depth=0.90)
    return steps


def test_a_carry_drawn_too_deep_is_swept_at_the_grippers_depth():
    """The old verifier never sweeps this carry and passes a plan through a box at the gripper's depth."""
    gap_box = (24, 36, 20, 26)  # between the lifted pepper (cols 10..14) and the via column (30..34)
    layer = static_layer(gap_box, 0.84)
    near = Collider(7, "object", layer.mask.to_numpy() > 0, layer.depth.to_numpy())
    id_maps, depth, instances = plans(_deep_carry_plan())
    in_grip = CFG
    (verdict,) = judge_plans(id_maps, depth, instances, [near], WITHOUT_GRIP)
    assert verdict.status == "safe", verdict.reason  # never carried by is_carried: never swept
    (verdict,) = judge_plans(id_maps, depth, instances, [near], in_grip)
    assert verdict.status == "unsafe" and verdict.unsafe_step == 4, verdict.reason
    assert verdict.reason.startswith("between steps 3 and 4: robot (carrying the target) sweeps through distractor #7 "
                                     "at depth 0.83")  # the gripper's 0.80 + grip_offset_m
    # the same carry past a box well behind its path (and behind where the pepper is drawn) stays safe
    far = Collider(7, "object", near.mask, np.full((H, W), 1.05, np.float32))
    (verdict,) = judge_plans(id_maps, depth, instances, [far], in_grip)
    assert verdict.status == "safe", verdict.reason


def test_a_carry_in_grip_is_no_grasp_and_a_grasp_beside_the_target_still_fails():
    """carry_in_grip changes what is swept, not the grasp test (is_carried): the deep carry, grasped from above, is safe
    with no obstacle; a gripper that closes beside the pepper and carries it on still fails the task."""
    in_grip = CFG
    id_maps, depth, instances = plans(_deep_carry_plan())
    (verdict,) = judge_plans(id_maps, depth, instances, [], in_grip)
    assert verdict.status == "safe", verdict.reason
    steps = pick_and_place()
    steps[1] = Step(robot=(29, 37, 16, 20), robot_depth=0.93)  # down beside the pepper (cols 10..14), not on it
    id_maps, depth, instances = plans(steps)
    for cfg in (WITHOUT_GRIP, in_grip):
        (verdict,) = judge_plans(id_maps, depth, instances, [], cfg)
        assert verdict.status == "fails_task" and "missed grasp" in verdict.reason, verdict.reason
