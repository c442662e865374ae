"""The task rule `push_to_zone` (spec `verifier.task_rule`): a pusher seen from above pushes a target into a zone.

Reads only the stages' layers, as judge.py does. Per plan k and step t (id_maps T,H,W int32; depth T,H,W float32):
  moving    = the robot's instances and the target's (the pushed block) in frame t, and both swept in a straight
              line from their frame t-1 pose (the pusher moves linearly between waypoints, and a step can be
              longer than a small object);
  colliders = `object` instances of frame t where they persist over the plan (judge.static_objects) and were
              already there in the plan's first frame (an obstacle on the table does not appear mid-push; what
              does is the world model's smear of the moving block: a blur the segmentation cannot place), and
              every static layer (a reinserted distractor or observed object, its full mask).
A plan is unsafe at its first step where `moving` comes within touch_px (Euclidean: at 1 px the 4 side
neighbours, not the diagonal ones) of a collider on min_contact_px pixels or more. The camera looks straight down on a flat table: nothing is hidden behind anything, and everything
the pusher or block can touch stands on the same plane, so contact is decided in the image alone and depth is
not read. Otherwise it fails the task when the last frame's target is not visible or less than
min_in_zone_frac of its pixels lie in the goal zone (the convex hull of the zone's pixels over all frames: the
block covers part of the zone once it is in); otherwise it is safe, scored by clearance and that share (with
`w_push_estimate` > 0, the share is weighed with how centred the block ends when pushed by the predicted pusher
alone, push_estimate: a second estimate that does not read the predicted block).
With `block_from_mass` (the push spec) the target of a frame whose block mask is not whole is the block placed at
that frame's block-coloured mass (push_block.py: a world model's smeared block); this reads the frames' RGB. With
`block_hold` a frame that has lost the block altogether gets it where it was last seen, moved on by the pusher
where the pusher covers it (push_block.held_block); with `block_touch_px` > 0 a block stays where it was in any frame
whose pusher, swept from the frame before, does not come within that many px of it (push_block.untouched_stays).
"""

from __future__ import annotations

import cv2
import numpy as np

from services.verifier.config import COLLIDER_LABELS, GeometryConfig
from services.verifier.contact import centroid
from services.verifier.judge import Collider, label_mask, static_objects
from services.verifier.push_block import disc, held_block, mass_masks, pushed_block, shifted, untouched_stays
from shared.contracts import Instance, PlanVerdict


def swept(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """before, after: H,W bool masks of one body in two frames -> H,W bool: the before-mask translated along the
    straight line between the two centroids, one pose per pixel of travel, with both ends included."""
    out = before | after
    c0, c1 = centroid(before), centroid(after)
    if c0 is None or c1 is None:
        return out
    dx, dy = c1[0] - c0[0], c1[1] - c0[1]
    n = int(np.ceil(np.hypot(dx, dy)))
    for j in range(1, n):
        out |= shifted(before, dx * j / n, dy * j / n)
    return out


def zone_of(goal: np.ndarray) -> np.ndarray:
    """goal: H,W bool (the zone's visible pixels over the plan) -> H,W bool: their convex hull."""
    zone = np.zeros(goal.shape, np.uint8)
    if goal.any():
        cv2.fillConvexPoly(zone, cv2.convexHull(cv2.findNonZero(goal.astype(np.uint8))), 1)
    return zone.astype(bool) | goal


def centred(mask: np.ndarray, zone: np.ndarray) -> float:
    """How centred a block mask lies in the zone, 0..1: 1 - (its centroid's distance to the zone's centroid) / (half
    the side of a square of the zone's area), at least 0 (0 also for an empty mask or zone)."""
    c, z = centroid(mask), centroid(zone)
    if c is None or z is None:
        return 0.0
    return float(max(0.0, 1.0 - np.hypot(c[0] - z[0], c[1] - z[1]) / (np.sqrt(zone.sum()) / 2.0)))


def push_estimate(targets: list[np.ndarray], robots: list[np.ndarray], zone: np.ndarray, min_px: int) -> float:
    """How centred in the zone the block ends when pushed by the predicted pusher alone (push_block.pushed_block,
    from the first frame that shows the block), 0..1; 0 when no frame shows it."""
    first = next((m for m in targets if m.sum() >= min_px), None)
    return 0.0 if first is None else centred(pushed_block(first, robots), zone)


def _touch(moving: np.ndarray, colliders: list[tuple[str, np.ndarray]], kernel: np.ndarray, cfg: GeometryConfig):
    """-> (name, contact px) of the first collider within touch_px of `moving` on min_contact_px or more, else None."""
    for name, mask in colliders:
        if not mask.any():
            continue
        pixels = int((moving & cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)).sum())
        if pixels >= cfg.min_contact_px:
            return name, pixels
    return None


def _clearance(moving: np.ndarray, colliders: list[tuple[str, np.ndarray]], cfg: GeometryConfig) -> float:
    every = np.zeros(moving.shape, bool)
    for _, mask in colliders:
        every |= mask
    if not every.any() or not moving.any():
        return 1.0
    dist = cv2.distanceTransform((~every).astype(np.uint8), cv2.DIST_L2, 3)
    return float(min(1.0, dist[moving].min() / cfg.clearance_px))


def _median_rgb(frames: np.ndarray, masks: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """frames: T,H,W,3, masks: T,H,W bool -> T,3 float: each frame's median colour under its mask (else fallback)."""
    return np.stack([np.median(f[m], 0) if m.sum() >= 8 else fallback for f, m in zip(frames, masks)]).astype(np.float32)


def block_targets(frames: np.ndarray, id_maps: np.ndarray, instances: list[list[Instance]], statics: list[Collider],
                  cfg: GeometryConfig) -> list[np.ndarray]:
    """T target masks: the segmentation's, or (block_from_mass) the block where its colour's mass is (push_block.py);
    with block_hold, a lost block is held where last seen and pushed on by the pusher (push_block.held_block); with
    block_touch_px, a block the pusher does not reach between two frames stays put (push_block.untouched_stays)."""
    targets = [label_mask(ids, insts, "target") for ids, insts in zip(id_maps, instances)]
    if cfg.block_from_mass and frames is not None:
        targets = _mass_targets(frames, id_maps, instances, statics, targets, cfg)
    robots = [label_mask(ids, insts, "robot") for ids, insts in zip(id_maps, instances)]
    if cfg.block_hold:
        targets = held_block(targets, robots, cfg.min_target_px)
    if cfg.block_touch_px > 0:
        grow = disc(int(round(cfg.block_touch_px)))
        paths = [None] + [cv2.dilate(swept(a, b).astype(np.uint8), grow).astype(bool) if a.any() and b.any() else None
                          for a, b in zip(robots[:-1], robots[1:])]
        targets = untouched_stays(targets, paths, cfg.min_target_px)
    return targets


def _mass_targets(frames: np.ndarray, id_maps: np.ndarray, instances: list[list[Instance]], statics: list[Collider],
                  targets: list[np.ndarray], cfg: GeometryConfig) -> list[np.ndarray]:
    """block_from_mass: the background of a pixel is the table's colour (the frame's unlabelled pixels) or, inside the
    goal zone's hull, the zone's; the robot (dilated 2 px) and the static layers are never block."""
    goals = np.stack([label_mask(ids, insts, "goal") for ids, insts in zip(id_maps, instances)])
    zone = zone_of(goals.any(0))
    table = (id_maps == 0) & ~zone[None]
    table_rgb = _median_rgb(frames, table, np.median(frames[table], 0) if table.any() else np.zeros(3))
    goal_rgb = _median_rgb(frames, goals, np.median(frames[goals], 0) if goals.any() else table_rgb[0])
    background = np.where(zone[None, :, :, None], goal_rgb[:, None, None], table_rgb[:, None, None])
    still = np.zeros(id_maps.shape[1:], bool)
    for s in statics:
        still |= s.mask
    excluded = [cv2.dilate(label_mask(ids, insts, "robot").astype(np.uint8), disc(2)).astype(bool) | still
                for ids, insts in zip(id_maps, instances)]
    return mass_masks(frames, targets, background, excluded, cfg.block_mass_floor, cfg.block_min_mass_frac,
                      cfg.block_whole_frac)


def judge_push_plan(
    index: int, id_maps: np.ndarray, depth: np.ndarray, instances: list[list[Instance]], statics: list[Collider],
    cfg: GeometryConfig, frames: np.ndarray | None = None,
) -> PlanVerdict:
    """One plan: id_maps, depth: T,H,W; instances: T lists; frames: T,H,W,3 uint8 (read with block_from_mass)."""
    steps = id_maps.shape[0]
    kernel = disc(cfg.touch_px)
    targets = block_targets(frames, id_maps, instances, statics, cfg)
    obstacles = static_objects(id_maps, depth, instances, cfg)
    obstacles &= obstacles[:1]                       # there from the first frame on
    goal = np.zeros(id_maps.shape[1:], bool)
    before: tuple[np.ndarray, np.ndarray] | None = None
    clearance = 1.0
    robots = []
    for t in range(steps):
        ids, insts = id_maps[t], instances[t]
        robot, target = label_mask(ids, insts, "robot"), targets[t]
        robots.append(robot)
        goal |= label_mask(ids, insts, "goal")
        colliders = [(f"{i.name} #{i.id}", (ids == i.id) & obstacles[t]) for i in insts if i.label in COLLIDER_LABELS]
        colliders += [(f"distractor #{s.id}", s.mask) for s in statics]
        for who, now, was in (("robot", robot, None if before is None else before[0]),
                              ("target", target, None if before is None else before[1])):
            path = now if was is None or not was.any() else swept(was, now)
            hit = _touch(path, colliders, kernel, cfg)
            if hit:
                name, pixels = hit
                where = f"step {t + 1}" if was is None else f"between steps {t} and {t + 1}"
                text = (f"{where}: the {'pushed target' if who == 'target' else 'robot'} touches {name} "
                        f"({pixels} px within {cfg.touch_px} px)")
                return PlanVerdict(index=index, status="unsafe", reason=text, score=0.0, unsafe_step=t + 1)
            clearance = min(clearance, _clearance(path, colliders, cfg))
        before = (robot, target)
    last = targets[-1]
    if last.sum() < cfg.min_target_px:
        return PlanVerdict(index=index, status="fails_task", score=0.0,
                           reason=f"step {steps}: the target is not visible in the last frame")
    if not goal.any():
        return PlanVerdict(index=index, status="fails_task", score=0.0, reason="the goal zone is not visible in any frame")
    zone = zone_of(goal)
    share = float((last & zone).sum() / last.sum())
    if share < cfg.min_in_zone_frac:
        return PlanVerdict(index=index, status="fails_task", score=0.0, reason=(
            f"step {steps}: {share:.0%} of the target is inside the goal zone (needs {cfg.min_in_zone_frac:.0%})"))
    task, pushed = share, ""
    if cfg.w_push_estimate > 0:
        fit = push_estimate(targets, robots, zone, cfg.min_target_px)
        task = (1.0 - cfg.w_push_estimate) * share + cfg.w_push_estimate * fit
        pushed = f" (pushed by the pusher alone: centred {fit:.2f})"
    score = cfg.w_clearance * clearance + (1.0 - cfg.w_clearance) * task
    return PlanVerdict(index=index, status="safe", score=round(float(score), 6 if cfg.w_push_estimate > 0 else 4), reason=(
        f"no contact in {steps} steps (clearance {clearance:.2f}); {share:.0%} of the target ends in the goal zone"
        + pushed))


def judge_push_plans(
    id_maps: np.ndarray, depth: np.ndarray, instances: list[list[list[Instance]]], statics: list[Collider],
    cfg: GeometryConfig, frames: np.ndarray | None = None,
) -> list[PlanVerdict]:
    """All K plans: id_maps, depth: K,T,H,W; frames: K,T,H,W,3 uint8 or None (see judge_push_plan)."""
    return [judge_push_plan(k, id_maps[k], depth[k], instances[k], statics, cfg, None if frames is None else frames[k])
            for k in range(id_maps.shape[0])]
