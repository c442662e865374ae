"""Ray-cast renderer: z-buffered analytic primitives, Lambertian light, 2x supersampling.

The static part of a scene (room, table, objects that never move) is rendered once into a cached
layer; each frame only the moving primitives (robot, carried pepper) are ray cast, inside their
screen rectangles, and composited on top by depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sim.camera import Camera
from sim.palette import PALETTE
from sim.primitives import Box, Primitive

FLOOR_Z = -0.75                                    # floor plane below the table top
WALL_Y = 1.1                                       # back wall plane behind the robot
TABLE_THICKNESS = 0.04
LIGHT_DIR = np.array([-0.35, -0.45, 0.82]) / np.linalg.norm([-0.35, -0.45, 0.82])
AMBIENT, DIFFUSE = 0.55, 0.5
SHADOW_DARKEN = 0.62                               # colour factor under a blob shadow


@dataclass
class Layer:
    """Supersampled buffers. t: S,S float64 ray distance; color: S,S,3 float32; inst: S,S int32."""

    t: np.ndarray
    color: np.ndarray
    inst: np.ndarray

    def copy(self) -> "Layer":
        return Layer(self.t.copy(), self.color.copy(), self.inst.copy())


@dataclass(frozen=True)
class BlobShadow:
    """A soft disc shadow cast straight down by a moving object at `position` (x, y, z)."""

    position: tuple[float, float, float]
    radius: float


@dataclass
class Frame:
    rgb: np.ndarray        # H,W,3 uint8
    depth: np.ndarray      # H,W float32, metres along the camera's optical axis
    instances: np.ndarray  # H,W int32, 0 = background/table


def table_primitive() -> Primitive:
    from shared.constants import TABLE_SIZE

    half = (TABLE_SIZE[0] / 2, TABLE_SIZE[1] / 2, TABLE_THICKNESS / 2)
    return Box(center=(0.0, 0.0, -TABLE_THICKNESS / 2), half=half, color=PALETTE["table"], instance=0)


class Renderer:
    def __init__(self, camera: Camera | None = None) -> None:
        self.camera = camera or Camera()
        self._room = self._render_room()

    def _render_room(self) -> Layer:
        cam = self.camera
        d = cam.dirs.reshape(-1, 3)
        o = cam.position
        t_floor = np.where(d[:, 2] < -1e-6, (FLOOR_Z - o[2]) / np.minimum(d[:, 2], -1e-6), np.inf)
        t_wall = np.where(d[:, 1] > 1e-6, (WALL_Y - o[1]) / np.maximum(d[:, 1], 1e-6), np.inf)
        floor_first = t_floor < t_wall
        t = np.where(floor_first, t_floor, t_wall)
        t = np.where(np.isfinite(t), t, 1e3)
        normal = np.where(floor_first[:, None], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0])
        base = np.where(floor_first[:, None], PALETTE["floor"], PALETTE["wall"]).astype(np.float32)
        color = base * self._shade(normal)[:, None]
        s = cam.size
        return Layer(t.reshape(s, s), color.reshape(s, s, 3).astype(np.float32), np.zeros((s, s), np.int32))

    @staticmethod
    def _shade(normals: np.ndarray) -> np.ndarray:
        return (AMBIENT + DIFFUSE * np.clip(normals @ LIGHT_DIR, 0, 1)).astype(np.float32)

    def draw(self, layer: Layer, primitives: list[Primitive]) -> Layer:
        """Ray cast `primitives` into `layer` in place (z-buffered) and return it."""
        cam = self.camera
        for prim in primitives:
            rect = cam.screen_rect(*prim.world_bounds())
            if rect is None:
                continue
            r0, r1, c0, c1 = rect
            dirs = cam.dirs[r0:r1, c0:c1].reshape(-1, 3)
            t, normal, local = prim.intersect(cam.position, dirs)
            t_sub = layer.t[r0:r1, c0:c1]
            closer = (t < t_sub.reshape(-1))
            if not closer.any():
                continue
            color = prim.base_colors(local[closer]) * self._shade(normal[closer])[:, None]
            mask = closer.reshape(r1 - r0, c1 - c0)
            t_sub[mask] = t[closer]
            layer.color[r0:r1, c0:c1][mask] = color
            layer.inst[r0:r1, c0:c1][mask] = prim.instance
        return layer

    def static_layer(self, primitives: list[Primitive]) -> Layer:
        """Room + table + the given never-moving primitives (cache it per scene)."""
        return self.draw(self._room.copy(), [table_primitive(), *primitives])

    def render(self, static: Layer, moving: list[Primitive], shadows: list[BlobShadow] = ()) -> Frame:
        layer = self.draw(static.copy(), moving)
        color = layer.color
        if shadows:
            color = self._apply_shadows(layer, shadows, {p.instance for p in moving})
        n = self.camera.params.image_size
        ss = self.camera.supersample
        rgb = cv2.resize(np.clip(color, 0, 255), (n, n), interpolation=cv2.INTER_AREA)
        zdepth = (layer.t * self.camera.forward_cos).reshape(n, ss, n, ss).transpose(0, 2, 1, 3).reshape(n, n, ss * ss)
        nearest = zdepth.argmin(2)
        depth = np.take_along_axis(zdepth, nearest[..., None], 2)[..., 0]
        inst = layer.inst.reshape(n, ss, n, ss).transpose(0, 2, 1, 3).reshape(n, n, ss * ss)
        instances = np.take_along_axis(inst, nearest[..., None], 2)[..., 0]
        return Frame(np.round(rgb).astype(np.uint8), depth.astype(np.float32), instances.astype(np.int32))

    def _apply_shadows(self, layer: Layer, shadows: list[BlobShadow], casters: set[int]) -> np.ndarray:
        cam = self.camera
        points = cam.position + cam.dirs * layer.t[..., None]              # S,S,3 world hits
        factor = np.ones(layer.t.shape, np.float32)
        receivers = ~np.isin(layer.inst, list(casters))
        for sh in shadows:
            px, py, pz = sh.position
            dist = np.hypot(points[..., 0] - px, points[..., 1] - py)
            below = points[..., 2] < pz - 0.01
            soft = np.clip((dist - sh.radius * 0.6) / (sh.radius * 0.4), 0, 1)
            shade = SHADOW_DARKEN + (1 - SHADOW_DARKEN) * soft
            factor = np.where(below & receivers, np.minimum(factor, shade), factor)
        return layer.color * factor[..., None]
