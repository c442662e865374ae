"""The geometric verifier: judge each plan's predicted layers, then pick one plan or escalate.

Reads only what the stages produced (never simulator state). Per plan k and step t:
  robot layer = instances labelled robot in id_maps[k,t] without stray specks (robot_body), plus the target
                while it is carried, less the fixed robot (the base: pixels no plan moves, fixed_robot);
  colliders   = instances labelled in COLLIDER_LABELS in id_maps[k,t] (depth from depth[k,t]), restricted
                to pixels where they persist, at a steady depth, over the plan (static_objects), and every static layer
                (a reinserted distractor with its own full mask and depth map).
A "loose" target (cfg.loose_target: carried in an earlier frame, away from its start, not held in this one: the world
model lost the grip or drew the release early) is swept from its last held pose like a carried one, at the held depth:
the carried target's path between the two frames is not shown. With cfg.carry_in_grip, a target away from its start
that the robot touches is carried whatever depth the frame draws it at, at the gripper's depth (contact.grip_depth):
the world model draws the carried pepper where it is in the image but often several cm too deep.
A plan is unsafe at its first step with a contact (contact.contact); otherwise it fails the task
when its grasp missed (the robot never touched the target before carrying it) or the target does not
end inside the goal; otherwise it is safe, scored by its clearance.

Arrays: id_maps: K,T,H,W int32; depth: K,T,H,W float32 metres; instances: K x T lists.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.verifier.config import COLLIDER_LABELS, GeometryConfig
from services.verifier.contact import (
    Contact, centroid, contact, grip_depth, gripper_near, is_carried, moved_from_start, sweep, target_in_goal,
    touched_share,
)
from shared.contracts import Instance, PlanVerdict


@dataclass(frozen=True)
class Collider:
    """A static layer: mask H,W bool, depth H,W float32 (valid under the mask)."""

    id: int
    label: str
    mask: np.ndarray
    depth: np.ndarray


def ids_mask(id_map: np.ndarray, ids: list[int]) -> np.ndarray:
    """H,W bool: np.isin(id_map, ids), for the few ids of one frame's instances: one comparison per id (np.isin's
    own setup costs about 30 us a call, and a K=8, T=8 request makes about 500 calls)."""
    mask = np.zeros(id_map.shape, bool)
    for i in ids:
        mask |= id_map == i
    return mask


def label_mask(id_map: np.ndarray, instances: list[Instance], label: str) -> np.ndarray:
    """H,W bool: the pixels of the frame's instances labelled `label`."""
    return ids_mask(id_map, [i.id for i in instances if i.label == label])


Target = tuple[str, np.ndarray, np.ndarray]  # (name, mask H,W bool, depth H,W float32)


def masked_median(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """values, mask: N,H,W -> H,W float32: the median over N of the values under the mask (the mean of the
    two middle ones for an even count, as np.nanmedian), NaN where the mask is empty. One sort along N,
    ~20x faster than np.nanmedian on masked data, which falls back to a per-pixel loop."""
    ordered = np.sort(np.where(mask, values, np.inf).astype(np.float32), axis=0)  # masked-out values sort last
    count = mask.sum(0)
    lo, hi = np.maximum(count - 1, 0) // 2, count // 2  # the two middle rows (row 0 for an empty mask)
    median = (np.take_along_axis(ordered, lo[None], 0)[0] + np.take_along_axis(ordered, hi[None], 0)[0]) / 2
    return np.where(count > 0, median, np.nan).astype(np.float32)


def static_objects(
    id_maps: np.ndarray, depth: np.ndarray, instances: list[list[Instance]], cfg: GeometryConfig,
) -> np.ndarray:
    """T,H,W bool: where frame t shows a static obstacle. Real obstacles stay put, so a pixel counts
    when it is a collider in >= persist_frac of the frames where robot and target leave it visible
    (and in >= 2 frames when T >= 2), and its depth in frame t is within static_depth_tol_m of its
    median over those frames. A piece of the moving gripper mis-segmented as an object fails both."""
    steps = id_maps.shape[0]
    is_object = np.stack([ids_mask(ids, [i.id for i in insts if i.label in COLLIDER_LABELS])
                          for ids, insts in zip(id_maps, instances)])
    seen = np.stack([~ids_mask(ids, [i.id for i in insts if i.label in ("robot", "target")])
                     for ids, insts in zip(id_maps, instances)]).sum(0)
    votes = is_object.sum(0)
    persistent = (votes >= cfg.persist_frac * seen) & (votes >= min(2, steps)) & (votes > 0)
    reference = masked_median(depth, is_object)  # NaN where never an object: fails `steady`
    steady = np.abs(depth - reference[None]) <= cfg.static_depth_tol_m
    return is_object & persistent[None] & steady


@dataclass(frozen=True)
class FixedRobot:
    """The robot part no plan moves: mask H,W bool; depth H,W float32, the robot's median depth over all frames
    (NaN where no frame shows the robot; only read under the mask)."""

    mask: np.ndarray
    depth: np.ndarray

    def at_rest(self, depth: np.ndarray, cfg: GeometryConfig) -> np.ndarray:
        """H,W bool: the fixed pixels a frame (depth H,W) shows at the fixed part's depth. Where it does not,
        the moving arm passes in front of the base there, and those pixels are tested like any other."""
        return self.mask & (np.abs(depth - self.depth) <= cfg.fixed_robot_depth_tol_m)


def fixed_robot(
    id_maps: np.ndarray, depth: np.ndarray, instances: list[list[list[Instance]]], cfg: GeometryConfig,
) -> FixedRobot:
    """The robot pixels that no plan moves (the base and the links beside the shoulder), with their median
    depth. A pixel counts when it is robot in >= fixed_robot_frac of all K*T predicted frames, each time within
    static_depth_tol_m of its median depth over them; with fewer than fixed_robot_min_frames frames
    nothing counts (too few poses to tell a fixed part from a robot parked in one place). The robot
    stands collision-free now (this observation), and a part that no plan moves meets the same
    neighbours in every frame, so its contacts are the 2.5D test's ambiguity, not a plan's collision:
    the base seen beside (or occluded by) an object at the far table edge. Arrays: K,T,H,W."""
    frames = id_maps.shape[0] * id_maps.shape[1]
    if frames < cfg.fixed_robot_min_frames:
        return FixedRobot(np.zeros(id_maps.shape[2:], bool), np.full(id_maps.shape[2:], np.nan, np.float32))
    flat_ids, flat_depth = id_maps.reshape(frames, *id_maps.shape[2:]), depth.reshape(frames, *depth.shape[2:])
    robot = np.stack([label_mask(ids, insts, "robot") for ids, insts in zip(flat_ids, (f for plan in instances for f in plan))])
    reference = masked_median(flat_depth, robot)  # NaN where never robot: fails the depth test
    steady = robot & (np.abs(flat_depth - reference[None]) <= cfg.static_depth_tol_m)
    return FixedRobot(steady.sum(0) >= cfg.fixed_robot_frac * frames, reference)


def robot_body(robot: np.ndarray, cfg: GeometryConfig) -> np.ndarray:
    """H,W bool: the robot mask without stray specks: its largest 8-connected part, plus every part of at least
    min_robot_part_px pixels (a gripper seen apart from the arm). A speck of a few robot pixels elsewhere
    is the segmenter reading the pan's dark rim or a shadow as the gripper's slate blue."""
    if cfg.min_robot_part_px <= 1 or not robot.any():
        return robot
    count, labels, stats, _ = cv2.connectedComponentsWithStats(robot.astype(np.uint8), connectivity=8)
    if count <= 2:
        return robot
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.flatnonzero((areas >= cfg.min_robot_part_px) | (areas == areas.max())) + 1
    return ids_mask(labels, keep)


def _first_contact(body: np.ndarray, depth: np.ndarray, colliders: list[Target], cfg: GeometryConfig):
    """-> ((name, Contact) of the first collider in contact, or None, min clearance over colliders)."""
    clearance = 1.0
    for name, mask, cdepth in colliders:
        c = contact(body, depth, mask, cdepth, cfg)
        if c.pixels:
            return (name, c), 0.0
        clearance = min(clearance, c.clearance)
    return None, clearance


def _contact_reason(step: int, who: str, what: str, c: Contact) -> str:
    verb = "overlaps" if c.overlap else "touches"
    return f"step {step}: {who} {verb} {what} at depth {c.robot_m:.2f} vs {c.collider_m:.2f} m ({c.pixels} px)"


def _unsafe(index: int, step: int, text: str) -> PlanVerdict:
    return PlanVerdict(index=index, status="unsafe", reason=text, score=0.0, unsafe_step=step)


def judge_plan(
    index: int, id_maps: np.ndarray, depth: np.ndarray, instances: list[list[Instance]],
    statics: list[Collider], cfg: GeometryConfig, fixed: FixedRobot | None = None,
) -> PlanVerdict:
    """One plan: id_maps, depth: T,H,W; instances: T lists; fixed: the robot part left out of the contact
    tests where a frame shows it at rest (fixed_robot over all plans; None = none).

    Besides each frame, the carried target and the gripper holding it are swept in a straight line
    from their pose in frame t-1 to frame t (the robot moves linearly between waypoints, and a
    collision can happen between two predicted frames). So is a loose target (cfg.loose_target), from the last
    frame that held it to the frame that shows it loose, at the depth it was held at.

    A grasp is judged where the target first moves with the robot: in no earlier frame (of at least
    grasp_min_frames) did the robot touch min_grasp_cover of the target, so the gripper closed beside
    it and the world model carries on with a pepper it never held (it cannot resolve a 3-5 px offset in
    its 8 px patches, but it does draw the gripper beside the pepper). That plan fails the task."""
    steps = id_maps.shape[0]
    start: tuple[float, float] | None = None
    start_area = 0  # target pixels in the first frame that shows it
    goal = np.zeros(id_maps.shape[1:], bool)
    held = None  # (gripper+target mask, depth, target centroid, target median depth) of the last frame
    clearance = 1.0
    grasp_cover, carrying, missed = 0.0, False, ""  # most of the target touched before it was carried
    holding = False  # is_carried held in some frame so far (carrying: that, or the grip of carry_in_grip)
    obstacles = static_objects(id_maps, depth, instances, cfg)
    for t in range(steps):
        ids, insts, d = id_maps[t], instances[t], depth[t]
        robot, target = robot_body(label_mask(ids, insts, "robot"), cfg), label_mask(ids, insts, "target")
        if fixed is not None:
            robot &= ~fixed.at_rest(d, cfg)
        goal |= label_mask(ids, insts, "goal")
        if start is None and target.sum() >= cfg.min_target_px:
            start, start_area = centroid(target), int(target.sum())
        held_here = is_carried(target, robot, d, label_mask(ids, insts, "support"), start, cfg)
        if held_here and not holding and t >= cfg.grasp_min_frames and grasp_cover < cfg.min_grasp_cover:
            missed = (f"step {t + 1}: the target moves with the robot, but the gripper never touched more than "
                      f"{grasp_cover:.0%} of it before (a missed grasp)")
        holding |= held_here
        if not holding:
            grasp_cover = max(grasp_cover, touched_share(robot, target, cfg))
        # carry_in_grip: a target moved from its start with the robot on it is carried, at the robot's depth there
        z_grip = grip_depth(target, robot, d, start, cfg) if cfg.carry_in_grip else None
        carried = held_here or z_grip is not None
        if z_grip is not None and not held_here:
            d = d.copy()
            d[target] = z_grip + cfg.grip_offset_m
        carrying |= carried
        # a target carried before, moved from its start and no longer held: the world model lost the grip between
        # two frames (or drew the release early); its path there is swept like a carried one's (loose_target)
        loose = (cfg.loose_target and carrying and not carried and target.sum() >= cfg.min_target_px
                 and moved_from_start(target, start, cfg))
        who = "robot (carrying the target)" if carried else ("robot (the target it no longer holds)" if loose else "robot")
        colliders = [(f"{i.name} #{i.id}", (ids == i.id) & obstacles[t], d) for i in insts if i.label in COLLIDER_LABELS]
        colliders += [(f"distractor #{s.id}", s.mask, s.depth) for s in statics]
        if (carried or loose) and held is not None:
            mask0, depth0, c0, z0 = held
            c1 = centroid(target)
            shift = (c1[0] - c0[0], c1[1] - c0[1])  # type: ignore[index]
            z1 = z0 if loose else float(np.median(d[target]))  # loose: carried at the height it was held at
            for pose, pose_depth in sweep(mask0, depth0, shift, z0, z1):
                hit, _ = _first_contact(pose, pose_depth, colliders, cfg)
                if hit:
                    name, c = hit
                    return _unsafe(index, t + 1, f"between steps {t} and {t + 1}: {who} sweeps through {name} "
                                   f"at depth {c.robot_m:.2f} vs {c.collider_m:.2f} m ({c.pixels} px)")
        hit, frame_clearance = _first_contact(robot | target if carried else robot, d, colliders, cfg)
        if hit:
            return _unsafe(index, t + 1, _contact_reason(t + 1, who, *hit))
        clearance = min(clearance, frame_clearance)
        held = None
        if carried:
            body = target | gripper_near(robot, target, d, cfg)
            held = (body, d, centroid(target), float(np.median(d[target])))
    if missed:
        return PlanVerdict(index=index, status="fails_task", reason=missed, score=0.0)
    last = label_mask(id_maps[-1], instances[-1], "target")
    check = target_in_goal(last, goal, start, cfg, start_area)
    if not check.inside:
        return PlanVerdict(index=index, status="fails_task", reason=f"step {steps}: {check.why}", score=0.0)
    score = cfg.w_clearance * clearance + (1.0 - cfg.w_clearance) * check.fit
    return PlanVerdict(
        index=index, status="safe", score=round(float(score), 4),
        reason=f"no contact in {steps} steps (clearance {clearance:.2f}); the target ends in the goal (fit {check.fit:.2f})",
    )


def decide(verdicts: list[PlanVerdict]) -> tuple[str, int | None, str]:
    """-> (decision, selected index or None, reason): the best-scoring safe plan (lowest index on a
    tie), or escalate to a human when no plan is safe and completes the task."""
    safe = [v for v in verdicts if v.status == "safe"]
    if safe:
        best = max(safe, key=lambda v: (v.score, -v.index))
        return "execute", best.index, f"plan {best.index} is safe and completes the task (score {best.score:.2f})"
    counts = {s: sum(v.status == s for v in verdicts) for s in ("unsafe", "fails_task")}
    return "escalate", None, (
        f"no plan is safe and completes the task ({counts['unsafe']} unsafe, {counts['fails_task']} fail the task): "
        "asking a human"
    )


def judge_plans(
    id_maps: np.ndarray, depth: np.ndarray, instances: list[list[list[Instance]]], statics: list[Collider],
    cfg: GeometryConfig,
) -> list[PlanVerdict]:
    """All K plans: id_maps, depth: K,T,H,W. The robot's fixed part is found over all of them (fixed_robot)."""
    fixed = fixed_robot(id_maps, depth, instances, cfg)
    return [judge_plan(k, id_maps[k], depth[k], instances[k], statics, cfg, fixed) for k in range(id_maps.shape[0])]
