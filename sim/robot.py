"""The robot: a base behind the far table edge, a 2-link arm (analytic IK, elbow up) and a
top-down parallel gripper. The gripper's position is its grasp point between the fingertips.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.palette import PALETTE
from sim.primitives import Box, Cylinder, Ellipsoid, Primitive

SHOULDER = np.array([0.0, 0.52, 0.30])   # world position of the shoulder joint (on the base)
BASE_RADIUS = 0.07
LINK_LENGTHS = (0.62, 0.60)              # shoulder->elbow, elbow->wrist
LINK_RADII = (0.034, 0.028)
SPHERES_PER_LINK = 16
WRIST_ABOVE_GRASP = 0.095                # wrist joint height above the grasp point

PALM_HALF = (0.062, 0.022, 0.018)        # palm box half extents
PALM_CENTER_Z = 0.066                    # above the grasp point
FINGER_HALF = (0.009, 0.018, 0.036)
FINGER_CENTER_Z = 0.014                  # finger boxes span grasp z - 0.022 .. + 0.05
FINGER_OFFSET = {"open": 0.058, "closed": 0.024, "holding": 0.050}  # finger centre |x| offset


@dataclass(frozen=True)
class ArmPose:
    grasp: np.ndarray     # (3,) gripper grasp point
    elbow: np.ndarray     # (3,)
    wrist: np.ndarray     # (3,)


def solve_arm(grasp: np.ndarray) -> ArmPose:
    """Elbow-up 2-link IK in the vertical plane through the shoulder and the wrist."""
    wrist = np.asarray(grasp, dtype=np.float64) + (0.0, 0.0, WRIST_ABOVE_GRASP)
    delta = wrist - SHOULDER
    rho = float(np.hypot(delta[0], delta[1]))
    heading = delta[:2] / rho if rho > 1e-6 else np.array([0.0, -1.0])
    l1, l2 = LINK_LENGTHS
    reach = float(np.clip(np.hypot(rho, delta[2]), abs(l1 - l2) + 1e-3, l1 + l2 - 1e-3))
    alpha = np.arctan2(delta[2], rho)
    beta = np.arccos(np.clip((l1**2 + reach**2 - l2**2) / (2 * l1 * reach), -1, 1))
    angle = alpha + beta
    elbow = SHOULDER + l1 * np.array([np.cos(angle) * heading[0], np.cos(angle) * heading[1], np.sin(angle)])
    return ArmPose(grasp=np.asarray(grasp, dtype=np.float64), elbow=elbow, wrist=wrist)


def _link_points(pose: ArmPose) -> tuple[np.ndarray, np.ndarray]:
    """-> sphere centres: L,3 and radii: L along shoulder->elbow->wrist."""
    s = np.linspace(0, 1, SPHERES_PER_LINK)[:, None]
    upper = SHOULDER + s * (pose.elbow - SHOULDER)
    lower = pose.elbow + s[1:] * (pose.wrist - pose.elbow)
    radii = np.r_[np.full(len(upper), LINK_RADII[0]), np.full(len(lower), LINK_RADII[1])]
    return np.vstack([upper, lower]), radii


def finger_offset(closed: bool, holding: bool) -> float:
    return FINGER_OFFSET["holding" if holding else "closed" if closed else "open"]


def robot_primitives(grasp: np.ndarray, closed: bool, holding: bool, instance: int) -> list[Primitive]:
    pose = solve_arm(grasp)
    link, gripper = PALETTE["robot_link"], PALETTE["robot_gripper"]
    prims: list[Primitive] = [
        Cylinder(center=(SHOULDER[0], SHOULDER[1], (SHOULDER[2] - 0.4) / 2), radius=BASE_RADIUS,
                 half_height=(SHOULDER[2] + 0.4) / 2, color=link, instance=instance)
    ]
    centres, radii = _link_points(pose)
    prims += [Ellipsoid(center=c, radii=(r, r, r), color=link, instance=instance) for c, r in zip(centres, radii)]
    g = pose.grasp
    prims.append(Box(center=g + (0, 0, PALM_CENTER_Z), half=PALM_HALF, color=gripper, instance=instance))
    off = finger_offset(closed, holding)
    for side in (-1.0, 1.0):
        prims.append(Box(center=g + (side * off, 0, FINGER_CENTER_Z), half=FINGER_HALF, color=gripper, instance=instance))
    return prims


def robot_collision_points(grasp: np.ndarray, closed: bool, holding: bool) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the robot body -> points: P,3 and margins: P (sphere radius or 0)."""
    pose = solve_arm(grasp)
    centres, radii = _link_points(pose)
    g = pose.grasp
    off = finger_offset(closed, holding)
    fz0 = FINGER_CENTER_Z - FINGER_HALF[2]
    pz0 = PALM_CENTER_Z - PALM_HALF[2]
    hand = [g + (sx * off, 0, fz0) for sx in (-1, 1)] + [g + (sx * off, 0, FINGER_CENTER_Z) for sx in (-1, 1)]
    hand += [g + (sx * PALM_HALF[0], sy * PALM_HALF[1], pz0) for sx in (-1, 1) for sy in (-1, 1)]
    hand += [g + (0, 0, PALM_CENTER_Z)]
    points = np.vstack([centres[2:], np.asarray(hand)])        # skip spheres inside the base
    margins = np.r_[radii[2:], np.zeros(len(hand))]
    return points, margins


def lowest_robot_z(grasp: np.ndarray) -> float:
    """Height of the fingertips' bottom for a grasp point."""
    return float(grasp[2] + FINGER_CENTER_Z - FINGER_HALF[2])
