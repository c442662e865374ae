"""The fixed third-person pinhole camera in front of and above the table, looking at it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.constants import IMAGE_SIZE

SUPERSAMPLE = 2  # rays per pixel side; the image is rendered at 2x and area-downsampled


@dataclass(frozen=True)
class CameraParams:
    position: tuple[float, float, float] = (0.0, -0.66, 1.02)
    look_at: tuple[float, float, float] = (0.0, 0.04, 0.0)
    up_hint: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 49.0          # full vertical (= horizontal) field of view
    image_size: int = IMAGE_SIZE


@dataclass
class Camera:
    params: CameraParams = field(default_factory=CameraParams)
    supersample: int = SUPERSAMPLE

    def __post_init__(self) -> None:
        p = self.params
        self.position = np.asarray(p.position, dtype=np.float64)
        forward = np.asarray(p.look_at) - self.position
        self.forward = forward / np.linalg.norm(forward)
        right = np.cross(self.forward, np.asarray(p.up_hint, dtype=np.float64))
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, self.forward)
        self.tan_half = float(np.tan(np.radians(p.fov_deg) / 2))
        self.size = p.image_size * self.supersample
        centres = (np.arange(self.size) + 0.5) / self.size * 2 - 1          # -1..1, left->right
        sx, sy = np.meshgrid(centres * self.tan_half, -centres * self.tan_half)
        dirs = self.forward + sx[..., None] * self.right + sy[..., None] * self.up
        self.dirs = dirs / np.linalg.norm(dirs, axis=2, keepdims=True)    # S,S,3 world unit rays
        self.forward_cos = self.dirs @ self.forward                          # S,S: t -> z-depth

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """points: N,3 world -> N,3 camera (right, up, forward)."""
        rel = np.asarray(points, dtype=np.float64) - self.position
        return np.stack([rel @ self.right, rel @ self.up, rel @ self.forward], axis=-1)

    def project(self, points: np.ndarray, supersampled: bool = False) -> np.ndarray:
        """points: N,3 world -> N,2 (col, row) pixel coordinates (continuous; 0.5 = first centre)."""
        cam = self.to_camera(points)
        size = self.size if supersampled else self.params.image_size
        z = np.maximum(cam[:, 2], 1e-6)
        col = (cam[:, 0] / z / self.tan_half + 1) / 2 * size
        row = (1 - cam[:, 1] / z / self.tan_half) / 2 * size
        return np.stack([col, row], axis=1)

    def screen_rect(self, lo: np.ndarray, hi: np.ndarray) -> tuple[int, int, int, int] | None:
        """A world AABB -> supersampled (row0, row1, col0, col1) covering it; None if off-screen."""
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        if np.any(self.to_camera(corners)[:, 2] < 0.05):
            return 0, self.size, 0, self.size
        px = self.project(corners, supersampled=True)
        c0, r0 = np.floor(px.min(0)).astype(int) - 1
        c1, r1 = np.ceil(px.max(0)).astype(int) + 1
        r0, c0 = max(r0, 0), max(c0, 0)
        r1, c1 = min(r1, self.size), min(c1, self.size)
        if r0 >= r1 or c0 >= c1:
            return None
        return r0, r1, c0, c1
