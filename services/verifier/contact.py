"""Layer geometry of one predicted frame: contact between the robot and a collider, and task tests.

Masks are H,W bool; depth maps H,W float32 metres along the camera axis (smaller = nearer).
A collider's depth map only needs to be valid under its mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.verifier.config import GeometryConfig

_FAR = np.float32(1e6)  # stands for "no collider pixel here" in the min/max depth filters
# cv2.distanceTransform(DIST_L2, 3) is a chamfer distance, 0.955 per horizontal or vertical step and 1.3693 per
# diagonal one (OpenCV's documented 3x3 mask), so it is at least 0.955 x the chessboard (L-inf) distance; a bit
# less is used for the bound, to stay clear of float rounding
_CHAMFER_PER_STEP = 0.95


@dataclass(frozen=True)
class Contact:
    """How the robot layer meets one collider in one frame.

    pixels: robot pixels in contact (0 = no contact); overlap: whether the two masks share pixels;
    robot_m / collider_m: median depths over the contact pixels (or over the image-adjacent band
    when there is no contact; nan when they are not even adjacent); clearance: 0..1, 0 at contact.
    """

    pixels: int
    overlap: bool
    robot_m: float
    collider_m: float
    clearance: float


def _kernel(radius: int) -> np.ndarray:
    return np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)


def contact(
    robot: np.ndarray, robot_depth: np.ndarray, collider: np.ndarray, collider_depth: np.ndarray,
    cfg: GeometryConfig,
) -> Contact:
    """Robot pixels with a collider pixel within touch_px whose depth is within the collider's local
    depth range (min..max over that neighbourhood, at most max_local_extent_m deep) widened by
    depth_tol_m in front and depth_tol_behind_m behind."""
    if not robot.any() or not collider.any():
        return Contact(0, False, float("nan"), float("nan"), 1.0)
    if (far := _far_apart(robot, collider, cfg)) is not None:
        return far
    return _contact_near(robot, robot_depth, collider, collider_depth, cfg)


def _box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(first row, last row, first column, last column) of a non-empty H,W bool mask (OpenCV's bounding box of
    its nonzero pixels: a few microseconds, where numpy's any / flatnonzero per axis took about 12)."""
    x, y, w, h = cv2.boundingRect(np.ascontiguousarray(mask).view(np.uint8))
    return y, y + h - 1, x, x + w - 1


def _far_apart(robot: np.ndarray, collider: np.ndarray, cfg: GeometryConfig) -> Contact | None:
    """contact()'s answer where the two masks' boxes lie more than touch_px apart (chessboard distance), without
    its filters: no robot pixel is then within touch_px of a collider pixel, so there is no band; and where the
    boxes are so far apart that even the chamfer distance must reach clearance_px, the clearance is 1. The same
    Contact as the full computation (tests/verifier/test_contact.py); None: the full computation is needed."""
    r0, r1, c0, c1 = _box(robot)
    s0, s1, t0, t1 = _box(collider)
    gap = max(s0 - r1, r0 - s1, t0 - c1, c0 - t1)  # chessboard distance between the boxes, in pixels
    if gap <= cfg.touch_px:
        return None
    if _CHAMFER_PER_STEP * gap >= cfg.clearance_px:
        return Contact(0, False, float("nan"), float("nan"), 1.0)
    dist = cv2.distanceTransform((~collider).astype(np.uint8), cv2.DIST_L2, 3)
    return Contact(0, False, float("nan"), float("nan"), float(min(1.0, dist[robot].min() / cfg.clearance_px)))


def _contact_near(
    robot: np.ndarray, robot_depth: np.ndarray, collider: np.ndarray, collider_depth: np.ndarray,
    cfg: GeometryConfig,
) -> Contact:
    """contact() by the depth filters over touch_px (both masks non-empty)."""
    kernel = _kernel(cfg.touch_px)
    cdepth = collider_depth.astype(np.float32)
    near_min = cv2.erode(np.where(collider, cdepth, _FAR), kernel)
    # the local range is capped: a mask mixing far pixels (a mis-segmented edge) must not span everything
    near_max = np.minimum(cv2.dilate(np.where(collider, cdepth, -_FAR), kernel), near_min + np.float32(cfg.max_local_extent_m))
    band = robot & (near_min < _FAR / 2)
    if not band.any():
        dist = cv2.distanceTransform((~collider).astype(np.uint8), cv2.DIST_L2, 3)
        clearance = float(min(1.0, dist[robot].min() / cfg.clearance_px))
        return Contact(0, False, float("nan"), float("nan"), clearance)
    rdepth = robot_depth.astype(np.float32)
    in_front = near_min - rdepth  # > 0: robot nearer than the collider's nearest local surface
    behind = rdepth - near_max  # > 0: robot farther than the collider's farthest local surface
    touching = band & (in_front < cfg.depth_tol_m) & (behind < cfg.depth_tol_behind_m)
    n = int(touching.sum())
    where = touching if n else band
    robot_m = float(np.median(rdepth[where]))
    collider_m = float(np.median(near_min[where]))
    if n >= cfg.min_contact_px:
        return Contact(n, bool((robot & collider).any()), robot_m, collider_m, 0.0)
    gap = np.maximum(in_front, behind)[band]
    clearance = float(np.clip(gap.min() / cfg.clearance_depth_m, 0.0, 1.0))
    return Contact(0, False, robot_m, collider_m, clearance)


def centroid(mask: np.ndarray) -> tuple[float, float] | None:
    """(x, y) pixel centroid of a non-empty mask, else None."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return None
    return float(xs.mean()), float(ys.mean())


def moved_from_start(target: np.ndarray, start: tuple[float, float] | None, cfg: GeometryConfig) -> bool:
    """The target's centroid lies carry_shift_px or more from `start` (x,y px, where it was first seen; None: not
    seen yet, so not moved)."""
    here = centroid(target)
    return start is not None and here is not None and bool(np.hypot(here[0] - start[0], here[1] - start[1])
                                                           >= cfg.carry_shift_px)


def grip_pixels(target: np.ndarray, robot: np.ndarray, cfg: GeometryConfig) -> np.ndarray:
    """H,W bool: the robot pixels within touch_px + 1 of the target (the gripper on it)."""
    return robot & (cv2.dilate(target.astype(np.uint8), _kernel(cfg.touch_px + 1)) > 0)


def is_carried(
    target: np.ndarray, robot: np.ndarray, depth: np.ndarray, support: np.ndarray,
    start: tuple[float, float] | None, cfg: GeometryConfig,
) -> bool:
    """The target moves with the robot: the robot touches it at a similar depth (within carry_depth_m:
    held, not lying below an opened gripper), and it either moved from where it was first seen
    (`start`, x,y px) by carry_shift_px or no longer rests on the support (board)."""
    if target.sum() < cfg.min_target_px or not robot.any():
        return False
    grip = grip_pixels(target, robot, cfg)
    if not grip.any():
        return False
    rim = target & (cv2.dilate(grip.astype(np.uint8), _kernel(cfg.touch_px + 1)) > 0)
    if abs(float(np.median(depth[grip])) - float(np.median(depth[rim]))) > cfg.carry_depth_m:
        return False
    if moved_from_start(target, start, cfg):
        return True
    ring = (cv2.dilate(target.astype(np.uint8), _kernel(2)) > 0) & ~target & ~robot
    return bool(ring.any()) and float(support[ring].mean()) < cfg.carry_support_frac


def grip_depth(
    target: np.ndarray, robot: np.ndarray, depth: np.ndarray, start: tuple[float, float] | None, cfg: GeometryConfig,
) -> float | None:
    """The depth (m) of a target in the robot's grip, whatever depth the frame draws the target at: the robot's median
    depth over its pixels within touch_px + 1 of the target, when the target is visible, at least min_contact_px robot
    pixels touch it and it moved carry_shift_px from where it was first seen (`start`); else None. A target moved from
    its start with the robot on it is carried, and the robot's depth there is the one to trust (cfg.carry_in_grip)."""
    if target.sum() < cfg.min_target_px or not robot.any() or not moved_from_start(target, start, cfg):
        return None
    grip = grip_pixels(target, robot, cfg)
    if int(grip.sum()) < cfg.min_contact_px:
        return None
    return float(np.median(depth[grip]))


def touched_share(robot: np.ndarray, target: np.ndarray, cfg: GeometryConfig) -> float:
    """The share of the target's pixels within touch_px of a robot pixel (0 when the target is not visible)."""
    if target.sum() < cfg.min_target_px:
        return 0.0
    near = cv2.dilate(robot.astype(np.uint8), _kernel(cfg.touch_px)) > 0
    return float(near[target].mean())


def gripper_near(robot: np.ndarray, target: np.ndarray, depth: np.ndarray, cfg: GeometryConfig) -> np.ndarray:
    """The robot pixels within grip_px of the target and carry_depth_m of its median depth: the
    gripper that moves rigidly with it (not the arm links behind it in the image)."""
    near = robot & (cv2.dilate(target.astype(np.uint8), _kernel(cfg.grip_px)) > 0)
    return near & (np.abs(depth - np.median(depth[target])) <= cfg.carry_depth_m)


def sweep(
    mask: np.ndarray, depth: np.ndarray, shift: tuple[float, float], z0: float, z1: float,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """A layer moved along a straight 3D line: in the image by `shift` (dx, dy px), its reference
    depth from z0 to z1 (m). -> the intermediate (mask, depth) poses strictly between start and end,
    one per pixel of travel. Depth is interpolated perspective-correctly (1/z is linear in image
    position along a projected 3D line), so no camera intrinsics are needed."""
    n = int(np.ceil(max(abs(shift[0]), abs(shift[1]))))
    h, w = mask.shape
    poses = []
    for k in range(1, n):
        s = k / n
        z = 1.0 / ((1.0 - s) / z0 + s / z1)
        affine = np.float32([[1, 0, s * shift[0]], [0, 1, s * shift[1]]])
        moved = cv2.warpAffine(mask.astype(np.uint8), affine, (w, h), flags=cv2.INTER_NEAREST) > 0
        moved_depth = cv2.warpAffine(depth.astype(np.float32), affine, (w, h), flags=cv2.INTER_NEAREST)
        poses.append((moved, moved_depth + np.float32(z - z0)))
    return poses


@dataclass(frozen=True)
class GoalCheck:
    """Where the target ends. inside: centroid inside the goal's convex hull; fit: 0..1, 1 at the
    hull's centroid; why: a sentence for the verdict when not inside."""

    inside: bool
    fit: float
    why: str


def target_in_goal(target: np.ndarray, goal: np.ndarray, start: tuple[float, float] | None, cfg: GeometryConfig,
                   start_area: int = 0) -> GoalCheck:
    """target: last frame's target mask; goal: goal mask (union over the plan's frames); start_area: target
    pixels in the first frame that showed it (0: unknown). A target that shrank below min_target_area_frac
    of that is a prediction fading between outcomes (the world model hedging), not a target in place."""
    if target.sum() < cfg.min_target_px:
        return GoalCheck(False, 0.0, "the target is not visible in the last frame")
    if start_area and target.sum() < cfg.min_target_area_frac * start_area:
        return GoalCheck(False, 0.0, f"only a faint trace of the target is left in the last frame "
                                     f"({int(target.sum())} of its {start_area} px at the start)")
    if not goal.any():
        return GoalCheck(False, 0.0, "the goal is not visible in any frame")
    cx, cy = centroid(target)  # type: ignore[misc]
    pts = cv2.findNonZero(goal.astype(np.uint8))
    hull = cv2.convexHull(pts)
    inside = cv2.pointPolygonTest(hull, (cx, cy), measureDist=False) >= 0
    gx, gy = centroid(goal)  # type: ignore[misc]
    radius = max(1.0, float(np.sqrt(cv2.contourArea(hull) / np.pi)))
    fit = float(np.clip(1.0 - np.hypot(cx - gx, cy - gy) / radius, 0.0, 1.0))
    if inside:
        return GoalCheck(True, fit, "")
    if start is not None and np.hypot(cx - start[0], cy - start[1]) < cfg.carry_shift_px:
        return GoalCheck(False, 0.0, "the target is still where it started (on the board) in the last frame")
    return GoalCheck(False, 0.0, f"the target ends at ({cx:.0f}, {cy:.0f}) px, outside the goal")
