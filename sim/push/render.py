"""Top-down rendering at 96 x 96: RGB (4x supersampled, area-averaged), instance ids and depth.

Layers, bottom to top: table, goal zone (painted, height 0), distractors (by height), block, pusher.
Nothing but the pusher rises above what it touches, so each pixel's depth is CAMERA_HEIGHT minus the
height of its top layer (the geometric "plane" depth that services/depth/README.md describes).
"""

from __future__ import annotations

import cv2
import numpy as np

from sim.push import scene as S
from sim.scene import Distractor

SUPER = 4                # supersampling factor of the RGB image
SHIFT = 4                # fixed-point bits of cv2.fillPoly's vertices
STRIPE_M = 0.025         # stripe period of patterned distractors (two colours), metres
CHECKER_M = 0.02         # checker square side, metres


def to_pixels(xy: np.ndarray, size: int = S.IMAGE_SIZE) -> np.ndarray:
    """...,2 table metres -> ...,2 (u, v) pixel coordinates of a size x size frame (continuous, pixel
    centres at +0.5): u = size/2 + x * px_per_m, v = size/2 - y * px_per_m."""
    xy = np.asarray(xy, dtype=np.float64)
    scale = size / (2 * S.TABLE_HALF)
    return np.stack([size / 2 + xy[..., 0] * scale, size / 2 - xy[..., 1] * scale], -1)


def footprint(d: Distractor, n: int = 32) -> np.ndarray:
    """N,2 outline of a distractor's footprint in table metres."""
    fx, fy = d.footprint
    if d.shape == "box":
        local = np.array([[-fx, -fy], [fx, -fy], [fx, fy], [-fx, fy]]) / 2
    elif d.shape in ("cylinder", "ellipsoid"):
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        local = np.stack([np.cos(a) * fx / 2, np.sin(a) * fy / 2], -1)
    else:
        local = np.asarray(d.vertices, dtype=np.float64)
    c, s = np.cos(d.yaw), np.sin(d.yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(d.center)


def disk(centre: tuple[float, float], radius: float, n: int = 40) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([np.cos(a), np.sin(a)], -1) * radius + np.asarray(centre)


def goal_outline(goal: tuple[float, float]) -> np.ndarray:
    g = S.GOAL_HALF
    return np.array([[-g, -g], [g, -g], [g, g], [-g, g]]) + np.asarray(goal)


def _fill(canvas: np.ndarray, outline_m: np.ndarray, value, size: int) -> None:
    pts = np.round((to_pixels(outline_m, size) - 0.5) * (1 << SHIFT)).astype(np.int32)
    cv2.fillPoly(canvas, [pts], value, lineType=cv2.LINE_8, shift=SHIFT)


def _pattern(d: Distractor, size: int) -> np.ndarray:
    """size,size,3 uint8: the distractor's colour (and pattern) over the whole frame."""
    base = np.empty((size, size, 3), np.uint8)
    base[:] = d.color
    if d.pattern == "solid" or d.pattern_color is None:
        return base
    scale = size / (2 * S.TABLE_HALF)
    centres = (np.arange(size) + 0.5)
    x = (centres[None, :] - size / 2) / scale - d.center[0]
    y = (size / 2 - centres[:, None]) / scale - d.center[1]
    c, s = np.cos(d.yaw), np.sin(d.yaw)
    lx, ly = c * x + s * y, -s * x + c * y
    if d.pattern == "stripes":
        alt = np.floor(lx / (STRIPE_M / 2)).astype(int) % 2 == 1
    else:
        alt = (np.floor(lx / CHECKER_M).astype(int) + np.floor(ly / CHECKER_M).astype(int)) % 2 == 1
    alt = np.broadcast_to(alt, (size, size))
    base[alt] = d.pattern_color
    return base


def layers(scene: S.PushScene) -> list[tuple[int, np.ndarray, float, object]]:
    """(instance id, outline in metres, height m, colour RGB or a Distractor for patterned fills), bottom first."""
    out: list[tuple[int, np.ndarray, float, object]] = [(S.GOAL_ID, goal_outline(scene.goal), 0.0, S.GOAL_RGB)]
    order = sorted(range(len(scene.distractors)), key=lambda i: scene.distractors[i].height)
    for i in order:
        d = scene.distractors[i]
        out.append((S.FIRST_DISTRACTOR_ID + i, footprint(d), d.height, d))
    out.append((S.BLOCK_ID, S.block_corners(scene.block), S.BLOCK_HEIGHT, S.BLOCK_RGB))
    out.append((S.PUSHER_ID, disk(scene.pusher, S.PUSHER_RADIUS), S.PUSHER_HEIGHT, S.PUSHER_RGB))
    return out


def render(scene: S.PushScene, size: int = S.IMAGE_SIZE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """-> rgb size,size,3 uint8; instances size,size int32; depth size,size float32 (metres)."""
    big = size * SUPER
    rgb = np.empty((big, big, 3), np.uint8)
    rgb[:] = S.TABLE_RGB
    ids = np.zeros((size, size), np.int32)
    height = np.zeros((size, size), np.float32)
    for inst, outline, h, colour in layers(scene):
        mask = np.zeros((big, big), np.uint8)
        _fill(mask, outline, 1, big)
        m = mask.astype(bool)
        if isinstance(colour, Distractor):
            rgb[m] = _pattern(colour, big)[m]
        else:
            rgb[m] = colour
        small = np.zeros((size, size), np.uint8)
        _fill(small, outline, 1, size)
        ids[small.astype(bool)] = inst
        height[small.astype(bool)] = h
    rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
    return rgb, ids, (S.CAMERA_HEIGHT - height).astype(np.float32)
