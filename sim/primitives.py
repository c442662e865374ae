"""Analytic solid primitives: vectorised ray intersection and point containment.

Every primitive has a local frame: a world `center` (3,) and a `yaw` about +z. Local geometry is
centred on the origin (a cylinder/prism/box spans z in [-half_height, +half_height]; a cup's
base is at local z = 0). Rays and points are given in world coordinates:
  origin: (3,) float, dirs: N,3 float (unit) -> t: N float (inf = miss), normal: N,3 (world).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MISS = np.inf
_EPS = 1e-9


def _rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class Primitive:
    center: np.ndarray
    yaw: float = 0.0
    color: tuple[int, int, int] = (255, 255, 255)
    pattern: str = "solid"                       # solid | stripes | checker
    pattern_color: tuple[int, int, int] | None = None
    pattern_cell: float = 0.03                   # metres per stripe / checker cell
    instance: int = 0

    def __post_init__(self) -> None:
        self.center = np.asarray(self.center, dtype=np.float64)
        self._rot = _rotation(self.yaw)          # local -> world

    # --- frames -----------------------------------------------------------------------------
    def to_local(self, points: np.ndarray) -> np.ndarray:
        return (points - self.center) @ self._rot

    def dirs_to_local(self, dirs: np.ndarray) -> np.ndarray:
        return dirs @ self._rot

    def normals_to_world(self, normals: np.ndarray) -> np.ndarray:
        return normals @ self._rot.T

    def world_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.local_bounds()
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        world = corners @ self._rot.T + self.center
        return world.min(0), world.max(0)

    # --- API ----------------------------------------------------------------------------------
    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> t: N, world normal: N,3, local hit point: N,3 (for patterns)."""
        o = self.to_local(origin[None])[0]
        d = self.dirs_to_local(dirs)
        t, n = self.local_hit(o, d)
        local = o + d * np.where(np.isfinite(t), t, 0.0)[:, None]
        return t, self.normals_to_world(n), local

    def contains(self, points: np.ndarray, margin: np.ndarray | float = 0.0) -> np.ndarray:
        """points: N,3 world; margin: N or scalar (inflate by it) -> N bool."""
        m = np.broadcast_to(np.asarray(margin, dtype=np.float64), (len(points),))
        return self.contains_local(self.to_local(points), m)

    def base_colors(self, local: np.ndarray, inner: np.ndarray | None = None) -> np.ndarray:
        """local: N,3 hit points -> N,3 float base colour (pattern applied)."""
        base = np.broadcast_to(np.asarray(self.color, dtype=np.float32), (len(local), 3)).copy()
        if self.pattern == "solid" or self.pattern_color is None:
            return base
        cells = np.floor(local / self.pattern_cell).astype(np.int64)
        odd = (cells[:, 0] % 2 == 1) if self.pattern == "stripes" else (cells.sum(1) % 2 == 1)
        base[odd] = self.pattern_color
        return base

    # --- per shape ----------------------------------------------------------------------------
    def local_hit(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def contains_local(self, p: np.ndarray, m: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


@dataclass
class Box(Primitive):
    half: tuple[float, float, float] = (0.05, 0.05, 0.05)

    def local_hit(self, o, d):
        h = np.asarray(self.half)
        inv = 1.0 / np.where(np.abs(d) < _EPS, _EPS, d)
        t1, t2 = (-h - o) * inv, (h - o) * inv
        near, far = np.minimum(t1, t2), np.maximum(t1, t2)
        t_near, t_far = near.max(1), far.min(1)
        hit = (t_far >= t_near) & (t_near > 0)
        axis = near.argmax(1)
        n = np.zeros_like(d)
        n[np.arange(len(d)), axis] = -np.sign(d[np.arange(len(d)), axis])
        return np.where(hit, t_near, MISS), n

    def contains_local(self, p, m):
        return np.all(np.abs(p) <= np.asarray(self.half) + m[:, None], axis=1)

    def local_bounds(self):
        h = np.asarray(self.half)
        return -h, h


def _caps(o, d, t_best, n_best, z_top, z_bottom, inside_xy):
    """Intersect horizontal caps at z_top (seen from above) and z_bottom (from below)."""
    for z_cap, facing, nz in ((z_top, d[:, 2] < 0, 1.0), (z_bottom, d[:, 2] > 0, -1.0)):
        t = (z_cap - o[2]) / np.where(np.abs(d[:, 2]) < _EPS, _EPS, d[:, 2])
        xy = o[:2] + d[:, :2] * t[:, None]
        ok = facing & (t > 0) & inside_xy(xy) & (t < t_best)
        t_best = np.where(ok, t, t_best)
        n_best[ok] = (0.0, 0.0, nz)
    return t_best, n_best


def _ray_circle(o, d, radius):
    """Entry/exit t of rays against an infinite vertical cylinder -> (t0, t1, valid)."""
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
    c = o[0] ** 2 + o[1] ** 2 - radius**2
    disc = b * b - 4 * a * c
    valid = (disc >= 0) & (a > _EPS)
    root = np.sqrt(np.maximum(disc, 0))
    a2 = np.where(a > _EPS, 2 * a, 1.0)
    return (-b - root) / a2, (-b + root) / a2, valid


@dataclass
class Cylinder(Primitive):
    radius: float = 0.05
    half_height: float = 0.05

    def local_hit(self, o, d):
        t0, _, valid = _ray_circle(o, d, self.radius)
        z = o[2] + d[:, 2] * t0
        side = valid & (t0 > 0) & (np.abs(z) <= self.half_height)
        t = np.where(side, t0, MISS)
        p = o + d * np.where(side, t0, 0)[:, None]
        n = np.zeros_like(d)
        n[:, :2] = p[:, :2] / self.radius
        r2 = self.radius**2
        return _caps(o, d, t, n, self.half_height, -self.half_height, lambda xy: (xy**2).sum(1) <= r2)

    def contains_local(self, p, m):
        r = np.hypot(p[:, 0], p[:, 1])
        return (r <= self.radius + m) & (np.abs(p[:, 2]) <= self.half_height + m)

    def local_bounds(self):
        h = np.array([self.radius, self.radius, self.half_height])
        return -h, h


@dataclass
class Ellipsoid(Primitive):
    radii: tuple[float, float, float] = (0.05, 0.05, 0.05)

    def local_hit(self, o, d):
        r = np.asarray(self.radii)
        os_, ds = o / r, d / r
        a = (ds**2).sum(1)
        b = 2 * (ds @ os_)
        c = os_ @ os_ - 1.0
        disc = b * b - 4 * a * c
        t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
        hit = (disc >= 0) & (t > 0)
        p = o + d * np.where(hit, t, 0)[:, None]
        n = p / r**2
        n /= np.linalg.norm(n, axis=1, keepdims=True) + _EPS
        return np.where(hit, t, MISS), n

    def contains_local(self, p, m):
        r = np.asarray(self.radii)[None] + m[:, None]
        return ((p / r) ** 2).sum(1) <= 1.0

    def local_bounds(self):
        r = np.asarray(self.radii)
        return -r, r


@dataclass
class Prism(Primitive):
    """A polygon (vertices: V,2 local xy) extruded over z in [-half_height, +half_height]."""

    vertices: np.ndarray = field(default_factory=lambda: np.zeros((3, 2)))
    half_height: float = 0.05

    def _inside(self, xy: np.ndarray) -> np.ndarray:
        v = np.asarray(self.vertices, dtype=np.float64)
        a, b = v, np.roll(v, -1, axis=0)
        x, y = xy[:, 0:1], xy[:, 1:2]
        crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
        dy = np.where(np.abs(b[:, 1] - a[:, 1]) < _EPS, _EPS, b[:, 1] - a[:, 1])
        x_at = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / dy[None]
        return (np.sum(crosses & (x < x_at), axis=1) % 2) == 1

    def _edge_distance(self, xy: np.ndarray) -> np.ndarray:
        v = np.asarray(self.vertices, dtype=np.float64)
        a, e = v, np.roll(v, -1, axis=0) - v
        rel = xy[:, None, :] - a[None]
        s = np.clip((rel * e[None]).sum(2) / ((e**2).sum(1)[None] + _EPS), 0, 1)
        return np.linalg.norm(rel - s[..., None] * e[None], axis=2).min(1)

    def local_hit(self, o, d):
        v = np.asarray(self.vertices, dtype=np.float64)
        a, e = v, np.roll(v, -1, axis=0) - v                      # V,2 edge starts and vectors
        cross = lambda u, w: u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]  # noqa: E731
        denom = cross(d[:, None, :2], e[None])                     # N,V
        denom = np.where(np.abs(denom) < _EPS, _EPS, denom)
        ao = a[None] - o[None, :2]                                 # 1,V,2
        t = cross(ao, e[None]) / denom
        s = cross(ao, d[:, None, :2]) / denom
        z = o[2] + d[:, 2:3] * t
        ok = (s >= 0) & (s <= 1) & (t > 0) & (np.abs(z) <= self.half_height)
        t = np.where(ok, t, MISS)
        edge = t.argmin(1)
        t_side = t[np.arange(len(d)), edge]
        en = np.stack([e[edge, 1], -e[edge, 0], np.zeros(len(d))], axis=1)
        en /= np.linalg.norm(en, axis=1, keepdims=True) + _EPS
        en *= -np.sign((en * d).sum(1, keepdims=True) + _EPS)
        return _caps(o, d, t_side, en, self.half_height, -self.half_height, self._inside)

    def contains_local(self, p, m):
        xy = p[:, :2]
        inside = self._inside(xy) | (self._edge_distance(xy) <= m)
        return inside & (np.abs(p[:, 2]) <= self.half_height + m)

    def local_bounds(self):
        v = np.asarray(self.vertices)
        return np.r_[v.min(0), -self.half_height], np.r_[v.max(0), self.half_height]


@dataclass
class Cup(Primitive):
    """An open vertical cup (a pan body): base at local z=0, rim at `height`, inner floor at `floor`."""

    radius: float = 0.1
    inner_radius: float = 0.09
    height: float = 0.06
    floor: float = 0.01
    inner_color: tuple[int, int, int] = (60, 60, 60)

    def local_hit(self, o, d):
        n = np.zeros_like(d)
        t0, _, valid = _ray_circle(o, d, self.radius)
        z0 = o[2] + d[:, 2] * t0
        outer = valid & (t0 > 0) & (z0 >= 0) & (z0 <= self.height)
        t = np.where(outer, t0, MISS)
        p = o + d * np.where(outer, t0, 0)[:, None]
        n[:, :2] = p[:, :2] / self.radius
        _, t1i, valid_i = _ray_circle(o, d, self.inner_radius)
        z1 = o[2] + d[:, 2] * t1i
        inner = valid_i & (t1i > 0) & (z1 >= self.floor) & (z1 <= self.height) & (t1i < t)
        t = np.where(inner, t1i, t)
        pi = o + d * np.where(inner, t1i, 0)[:, None]
        n[inner, :2] = -pi[inner, :2] / self.inner_radius
        n[inner, 2] = 0
        r2, ri2 = self.radius**2, self.inner_radius**2
        rim = lambda xy: ((xy**2).sum(1) <= r2) & ((xy**2).sum(1) >= ri2)  # noqa: E731
        t, n = _caps(o, d, t, n, self.height, -1e3, rim)
        t, n = _caps(o, d, t, n, self.floor, -1e3, lambda xy: (xy**2).sum(1) <= ri2)
        return t, n

    def base_colors(self, local, inner=None):
        base = super().base_colors(local)
        r = np.hypot(local[:, 0], local[:, 1])
        inside = (r < self.inner_radius - 1e-4) | ((r < self.inner_radius + 1e-4) & (local[:, 2] > self.floor - 1e-4) & (local[:, 2] < self.height - 1e-4))
        base[inside] = self.inner_color
        return base

    def contains_local(self, p, m):
        r = np.hypot(p[:, 0], p[:, 1])
        wall = (r >= self.inner_radius - m) & (r <= self.radius + m) & (p[:, 2] >= -m) & (p[:, 2] <= self.height + m)
        base = (r <= self.radius + m) & (p[:, 2] >= -m) & (p[:, 2] <= self.floor + m)
        return wall | base

    def local_bounds(self):
        return np.array([-self.radius, -self.radius, 0.0]), np.array([self.radius, self.radius, self.height])
