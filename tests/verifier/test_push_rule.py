"""The `push_to_zone` task rule on hand-made 96x96 layers: a pusher (robot) pushes a block (target) into a zone."""

from pathlib import Path

import numpy as np
import pytest

from services.verifier.backends.geometric import GeometricBackend
from services.verifier.config import configs_from_spec
from services.verifier.judge import Collider
from services.verifier.push_rule import judge_push_plan, swept
from shared.contracts import Instance
from shared.spec import load_spec

H = W = 96
SPEC = load_spec(Path(__file__).resolve().parents[1] / "spec" / "push_like.yaml")
_, CFG = configs_from_spec(SPEC)
ROBOT, BLOCK, ZONE, OBJECT = 1, 2, 3, 4
LABELS = {ROBOT: ("robot", "robot"), BLOCK: ("target", "block"), ZONE: ("goal", "goal_zone"), OBJECT: ("object", "object")}


def frame(pusher, block, obstacle=None):
    """pusher: (x, y) centre of a 7 px disc; block: (x0, y0) corner of a 10 px square; obstacle: (x0, y0) of 8 px."""
    ids = np.zeros((H, W), np.int32)
    ids[60:90, 60:90] = ZONE
    if obstacle is not None:
        ids[obstacle[1]:obstacle[1] + 8, obstacle[0]:obstacle[0] + 8] = OBJECT
    ids[block[1]:block[1] + 10, block[0]:block[0] + 10] = BLOCK
    yy, xx = np.mgrid[:H, :W]
    ids[(xx - pusher[0]) ** 2 + (yy - pusher[1]) ** 2 <= 12] = ROBOT
    insts = [Instance(id=i, label=LABELS[i][0], name=LABELS[i][1], score=1.0, bbox=[0, 0, 1, 1], area=int((ids == i).sum()))
             for i in sorted(set(np.unique(ids)) - {0})]
    return ids, insts


def plan(frames):
    ids = np.stack([f[0] for f in frames])
    return ids, np.ones(ids.shape, np.float32), [f[1] for f in frames]


def push_path(obstacle=None, end=(66, 66)):
    """The block moves from (30, 30) to `end` in 4 steps, the pusher just behind it."""
    out = []
    for j in range(1, 5):
        bx, by = 30 + (end[0] - 30) * j // 4, 30 + (end[1] - 30) * j // 4
        out.append(frame((bx - 5, by - 5), (bx, by), obstacle))
    return plan(out)


def test_a_block_pushed_into_the_zone_is_safe():
    verdict = judge_push_plan(0, *push_path(), [], CFG)
    assert verdict.status == "safe", verdict.reason
    assert 0 < verdict.score <= 1


def test_a_block_left_outside_the_zone_fails_the_task():
    verdict = judge_push_plan(0, *push_path(end=(34, 34)), [], CFG)
    assert verdict.status == "fails_task" and "goal zone" in verdict.reason


def test_the_pushed_block_touching_an_object_is_unsafe():
    verdict = judge_push_plan(0, *push_path(obstacle=(52, 40)), [], CFG)
    assert verdict.status == "unsafe", verdict.reason
    assert verdict.unsafe_step is not None


def test_a_static_distractor_layer_crossed_between_two_frames_is_unsafe():
    """The block jumps over a thin reinserted distractor between two frames: the swept path hits it."""
    mask = np.zeros((H, W), bool)
    mask[10:20, 47:49] = True
    frames = [frame((25, 14), (30, 10)), frame((60, 14), (65, 10)), frame((62, 60), (66, 66))]
    verdict = judge_push_plan(0, *plan(frames), [Collider(9, "object", mask, np.ones((H, W), np.float32))], CFG)
    assert verdict.status == "unsafe" and "between steps 1 and 2" in verdict.reason and "distractor #9" in verdict.reason


def test_swept_covers_the_line_between_two_poses():
    a = np.zeros((H, W), bool)
    a[10:12, 10:12] = True
    b = np.roll(a, 20, axis=1)
    path = swept(a, b)
    assert path[10, 20] and path[11, 25] and not path[20, 20]


def test_the_backend_takes_the_task_rule_from_the_spec():
    backend = GeometricBackend(*configs_from_spec(SPEC), task_rule=SPEC.verifier.task_rule)
    ids, depth, insts = push_path()
    frames = np.zeros((1, *ids.shape, 3), np.uint8)
    judged = backend.verify("push", frames, ids[None], [insts], depth[None], [])
    assert judged.decision == "execute" and judged.selected == 0
    ids, depth, insts = push_path(obstacle=(52, 40))            # only the pushed block touches the object
    assert backend.verify("push", frames, ids[None], [insts], depth[None], []).decision == "escalate"
    assert "push_to_zone" in backend.model
    with pytest.raises(ValueError, match="unknown task rule"):
        GeometricBackend(task_rule="stack_blocks")


def test_rims_meeting_only_at_a_corner_do_not_touch():
    from services.verifier.push_rule import disc

    assert disc(1).tolist() == [[0, 1, 0], [1, 1, 1], [0, 1, 0]] and disc(0).tolist() == [[1]]
    robot = np.zeros((H, W), bool)
    robot[10:14, 10:14] = True
    corner = np.zeros((H, W), bool)
    corner[14:18, 14:18] = True                          # diagonal neighbour of the robot's corner pixel only
    ids = np.where(robot, ROBOT, 0).astype(np.int32)
    insts = [Instance(id=ROBOT, label="robot", name="robot", score=1.0, bbox=[10, 10, 14, 14], area=16)]
    layer = Collider(9, "object", corner, np.ones((H, W), np.float32))
    verdict = judge_push_plan(0, ids[None], np.ones((1, H, W), np.float32), [insts], [layer], CFG)
    assert verdict.status != "unsafe", verdict.reason
    layer = Collider(9, "object", np.roll(robot, 4, axis=0), np.ones((H, W), np.float32))   # shares a 4-px edge
    verdict = judge_push_plan(0, ids[None], np.ones((1, H, W), np.float32), [insts], [layer], CFG)
    assert verdict.status == "unsafe"


def test_an_object_that_appears_mid_push_beside_the_block_is_no_obstacle():
    """The world model's smear of a moving block reads as an `object` next to it from some frame on; an obstacle on
    the table is there from the first frame (test_the_pushed_block_touching_an_object_is_unsafe)."""
    ids, depth, insts = push_path()
    assert (ids[1][48:58, 48:58] == BLOCK).all()
    for t in (1, 2, 3):                                  # beside the block at step 2, then left behind
        ids[t][48:55, 58:62] = OBJECT
        insts[t] = insts[t] + [Instance(id=OBJECT, label="object", name="object", score=1.0, bbox=[58, 48, 62, 55],
                                        area=28)]
    verdict = judge_push_plan(0, ids, depth, insts, [], CFG)
    assert verdict.status == "safe", verdict.reason
    ids[0][48:55, 58:62] = OBJECT                        # there from the first frame: an obstacle the block touches
    insts[0] = insts[0] + [insts[1][-1]]
    assert judge_push_plan(0, ids, depth, insts, [], CFG).status == "unsafe"


TABLE_RGB, BLOCK_RGB, ZONE_RGB, PUSHER_RGB = (206, 202, 192), (214, 72, 48), (156, 206, 150), (40, 84, 206)


def painted(ids: np.ndarray, blurred_block: tuple[int, int] | None = None, sigma: float = 3.0,
            strength: float = 1.0) -> np.ndarray:
    """ids: H,W -> H,W,3 uint8 in the push palette; blurred_block: (x0, y0) of a 10 px block drawn as a Gaussian
    smear (a world model unsure of the pushed block), `strength` its share of the block's colour mass."""
    rgb = np.empty((H, W, 3), np.float32)
    rgb[:] = TABLE_RGB
    for iid, colour in ((ZONE, ZONE_RGB), (BLOCK, BLOCK_RGB), (ROBOT, PUSHER_RGB)):
        rgb[ids == iid] = colour
    if blurred_block is not None:
        import cv2

        share = np.zeros((H, W), np.float32)
        share[blurred_block[1]:blurred_block[1] + 10, blurred_block[0]:blurred_block[0] + 10] = strength
        share = cv2.GaussianBlur(share, (0, 0), sigma)[..., None]
        rgb = (1 - share) * rgb + share * np.float32(BLOCK_RGB)
    return rgb.round().astype(np.uint8)


def smeared_push(end=(66, 66), strength=1.0):
    """push_path, but the last frame's block is a smear the segmentation left unlabelled (table or zone)."""
    ids, depth, insts = push_path(end=end)
    frames = np.stack([painted(i) for i in ids])
    ids[-1][ids[-1] == BLOCK] = 0
    inside = (slice(60, 90), slice(60, 90))
    ids[-1][inside][ids[-1][inside] == 0] = ZONE
    insts[-1] = [i for i in insts[-1] if i.label != "target"]
    frames[-1] = painted(ids[-1], blurred_block=end, strength=strength)
    return ids, depth, insts, frames


def test_a_smeared_block_is_found_where_its_colour_mass_is():
    import dataclasses

    ids, depth, insts, frames = smeared_push()
    assert judge_push_plan(0, ids, depth, insts, [], CFG, frames).reason.endswith("not visible in the last frame")
    mass = dataclasses.replace(CFG, block_from_mass=True)
    verdict = judge_push_plan(0, ids, depth, insts, [], mass, frames)
    assert verdict.status == "safe" and "ends in the goal zone" in verdict.reason, verdict.reason
    ids, depth, insts, frames = smeared_push(end=(34, 34))          # smeared outside the zone: still fails
    verdict = judge_push_plan(0, ids, depth, insts, [], mass, frames)
    assert verdict.status == "fails_task" and "inside the goal zone" in verdict.reason, verdict.reason


def test_a_faded_block_stays_lost_and_the_mass_is_never_the_pusher():
    import dataclasses

    from services.verifier.push_block import block_share

    mass = dataclasses.replace(CFG, block_from_mass=True)
    ids, depth, insts, frames = smeared_push(strength=0.25)          # a quarter of the block's colour is left
    verdict = judge_push_plan(0, ids, depth, insts, [], mass, frames)
    assert verdict.reason.endswith("not visible in the last frame"), verdict.reason
    pusher = np.full((1, 1, 3), PUSHER_RGB, np.uint8)                # blue is no mix of table and red
    assert block_share(pusher, np.full((1, 1, 3), TABLE_RGB, np.float32), np.float32(BLOCK_RGB))[0, 0] == 0.0


def test_the_mass_rule_is_off_by_default_and_needs_frames():
    ids, depth, insts, frames = smeared_push()
    assert not CFG.block_from_mass
    assert judge_push_plan(0, ids, depth, insts, [], CFG).status == "fails_task"


def lost_push(pusher_end=(70, 70), obstacle=None):
    """push_path into the zone, then two frames in which the world model has lost the block altogether (no mask, no
    colour mass) while the pusher moves on to `pusher_end`."""
    frames = [frame((bx - 5, by - 5), (bx, by), obstacle) for bx, by in ((39, 39), (48, 48), (57, 57), (66, 66))]
    mid = ((61 + pusher_end[0]) // 2, (61 + pusher_end[1]) // 2)
    for pusher in (mid, pusher_end):
        ids, insts = frame(pusher, (0, 0), obstacle)
        ids[ids == BLOCK] = 0
        frames.append((ids, [i for i in insts if i.label != "target"]))
    return plan(frames)


def test_a_lost_block_is_held_where_last_seen_and_pushed_on_by_the_pusher():
    import dataclasses

    from services.verifier.push_block import held_block

    ids, depth, insts = lost_push()
    assert judge_push_plan(0, ids, depth, insts, [], CFG).reason.endswith("not visible in the last frame")
    hold = dataclasses.replace(CFG, block_hold=True)
    verdict = judge_push_plan(0, ids, depth, insts, [], hold)
    assert verdict.status == "safe" and "ends in the goal zone" in verdict.reason, verdict.reason
    targets = [i == BLOCK for i in ids]
    robots = [i == ROBOT for i in ids]
    held = held_block(targets, robots, 2)
    assert (held[4] != targets[3]).any()                                                # the pusher moved it
    ys, xs = np.nonzero(held[-1])
    assert xs.mean() > 71 and ys.mean() > 71 and not (held[-1] & robots[-1]).any()     # on along the push, clear of it
    still = held_block(targets[:4] + [np.zeros_like(targets[0])], robots[:4] + [robots[3]], 2)
    assert (still[-1] == targets[3]).all()                                              # untouched: stays put
    assert not held_block([np.zeros_like(targets[0])] * 2, robots[:2], 2)[1].any()      # never seen: nothing made up


def test_a_held_block_pushed_into_an_object_is_unsafe():
    import dataclasses

    hold = dataclasses.replace(CFG, block_hold=True)
    ids, depth, insts = lost_push(obstacle=(77, 77))        # just beyond the last seen block, on the push's line
    assert judge_push_plan(0, ids, depth, insts, [], CFG).status == "fails_task"
    verdict = judge_push_plan(0, ids, depth, insts, [], hold)
    assert verdict.status == "unsafe" and "pushed target" in verdict.reason, verdict.reason
    assert not CFG.block_hold


def test_a_block_the_pusher_never_reaches_stays_where_it_was():
    """The world model moves the block into the zone while the pusher passes far from it (a miss): with block_touch_px
    the block stays put and the plan fails the task; a real push still moves it."""
    import dataclasses

    touch = dataclasses.replace(CFG, block_touch_px=3.0)
    frames = [frame((10, 80 - 4 * j), (30 + 9 * j, 30 + 9 * j)) for j in range(1, 5)]
    assert judge_push_plan(0, *plan(frames), [], CFG).status == "safe"
    verdict = judge_push_plan(0, *plan(frames), [], touch)
    assert verdict.status == "fails_task" and "inside the goal zone" in verdict.reason, verdict.reason
    assert judge_push_plan(0, *push_path(), [], touch).status == "safe"
    assert judge_push_plan(0, *push_path(obstacle=(52, 40)), [], touch).status == "unsafe"
    assert CFG.block_touch_px == 0


def miss_path():
    """The world model's miss: the block drawn moving into the zone exactly as in push_path(), while the pusher, beside
    the block from the first frame on, drives along its top edge without ever reaching it."""
    out = []
    for j in range(1, 5):
        bx, by = 30 + 36 * j // 4, 30 + 36 * j // 4
        out.append(frame((34 + 10 * (j - 1), 34), (bx, by)))
    return plan(out)


def test_a_miss_whose_predicted_block_ties_a_push_loses_to_the_push():
    """Both plans' predicted blocks end wholly in the zone with full clearance: the same score by the predicted block
    alone, so the lower index (the miss) won the tie. Pushed by the pusher alone, the miss's block never moves and the
    push's ends in the zone: with w_push_estimate the push scores higher and is chosen."""
    import dataclasses

    from services.verifier.judge import decide
    from services.verifier.push_block import pushed_block
    from services.verifier.push_rule import judge_push_plans

    plans = [miss_path(), push_path()]
    ids = np.stack([p[0] for p in plans])
    depth, insts = np.stack([p[1] for p in plans]), [p[2] for p in plans]
    old = dataclasses.replace(CFG, w_clearance=0.5, min_in_zone_frac=0.5)
    before = judge_push_plans(ids, depth, insts, [], old)
    assert [v.status for v in before] == ["safe", "safe"] and before[0].score == before[1].score == 1.0
    assert decide(before)[1] == 0                                                       # the miss, on its index
    now = judge_push_plans(ids, depth, insts, [], dataclasses.replace(old, w_push_estimate=0.02))
    assert [v.status for v in now] == ["safe", "safe"]                                 # the threshold is unchanged
    assert now[1].score > now[0].score and decide(now)[1] == 1
    assert "pushed by the pusher alone: centred 0.00" in now[0].reason
    miss, push = ([i == BLOCK for i in p[0]] for p in plans)
    robots = [[i == ROBOT for i in p[0]] for p in plans]
    assert (pushed_block(miss[0], robots[0]) == miss[0]).all()                          # never reached: stays put
    ys, xs = np.nonzero(pushed_block(push[0], robots[1]))
    assert xs.mean() > 60 and ys.mean() > 60                                             # pushed on into the zone
    assert CFG.w_push_estimate == 0
