"""Static convex obstacles and the range sensor of thesis Ch. 8–10: pure geometry, no Zenoh, no Rerun.

Shapes: :class:`CircleObs`, :class:`EllipseObs`, :class:`PolygonObs` (convex, any vertex order).
Each gives, vectorised over points ``p`` (k, 2) in metres:

- ``distance(p)`` (k,): the Euclidean distance to the shape's boundary, **negative inside**
  (a signed clearance; a pointwise robot collides when it is <= its body radius);
- ``ray(o, d, r_max)`` (k,): the first hit along each ray ``o + t·d`` (``d`` (k, 2) unit), t in
  [0, r_max], ``inf`` when it misses;
- ``outline(n)`` (n, 2): boundary points, for drawing.

:func:`scan` is the sensor: ``n_rays`` rays evenly spaced over 2π from the robot, each returning
the first obstacle point within the radius R (the "visible points" of Ch. 8, eq. 8.2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class CircleObs:
    """Disk of centre (cx, cy) and radius r (m)."""

    cx: float
    cy: float
    r: float

    def distance(self, p: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(p)
        return np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy) - self.r

    def ray(self, o: np.ndarray, d: np.ndarray, r_max: float) -> np.ndarray:
        d = np.atleast_2d(d)
        f = np.asarray(o, float) - (self.cx, self.cy)
        b = d @ f
        c = float(f @ f) - self.r * self.r
        disc = b * b - c
        out = np.full(len(d), np.inf)
        ok = disc >= 0
        sq = np.sqrt(np.where(ok, disc, 0.0))
        t1 = -b - sq
        t2 = -b + sq
        t = np.where(t1 >= 0, t1, np.where(t2 >= 0, 0.0 if c <= 0 else np.inf, np.inf))
        hit = ok & (t <= r_max)
        out[hit] = t[hit]
        return out

    def outline(self, n: int = 64) -> np.ndarray:
        a = np.linspace(0, 2 * math.pi, n, endpoint=False)
        return np.c_[self.cx + self.r * np.cos(a), self.cy + self.r * np.sin(a)]

    def bounding_radius(self) -> float:
        return self.r

    @property
    def centre(self) -> tuple[float, float]:
        return (self.cx, self.cy)


@dataclass(frozen=True)
class EllipseObs:
    """Ellipse of centre (cx, cy), semi-axes a >= b... (any order), rotated by ``angle`` (rad)."""

    cx: float
    cy: float
    a: float
    b: float
    angle: float = 0.0

    def _local(self, p: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(p) - (self.cx, self.cy)
        return p @ _rot(self.angle)  # rows: R^T p

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Exact (to ~1e-12 m): the Lagrange parameter t of the nearest boundary point solves
        f(t) = Σ (a_i q_i / (t + a_i²))² − 1 = 0, f convex and decreasing on (−b², ∞) with b the
        shorter semi-axis (the root is > 0 outside, in (−b², 0) inside). Newton's method from the
        lower bound max_i(a_i q_i − a_i²) climbs to the root monotonically. On the major axis
        inside, the nearest point is off the axis (no root above −b²): closed form."""
        q = np.abs(self._local(p))
        a, b = self.a, self.b
        if a < b:  # make y the shorter axis
            q, a, b = q[:, ::-1], b, a
        inside = (q[:, 0] / a) ** 2 + (q[:, 1] / b) ** 2 < 1.0
        lo = -b * b
        t = np.maximum(np.maximum(a * q[:, 0] - a * a, b * q[:, 1] - b * b), lo)
        aq2, bq2 = (a * q[:, 0]) ** 2, (b * q[:, 1]) ** 2
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for _ in range(60):
                ua, ub = t + a * a, t + b * b
                f = aq2 / ua ** 2 + bq2 / ub ** 2 - 1.0
                fp = -2.0 * (aq2 / ua ** 3 + bq2 / ub ** 3)
                step = np.where((f > 0) & (fp < 0), f / fp, 0.0)
                t = np.maximum(t - step, lo)
                if float(np.max(np.abs(step))) <= 1e-15 * (1.0 + float(np.max(np.abs(t)))):
                    break
            x = np.minimum(a, a * a * q[:, 0] / (t + a * a))
            y = np.where(q[:, 1] > 0, b * b * q[:, 1] / (t + b * b), 0.0)
        axis = inside & (q[:, 1] < 1e-12)  # on the major axis, inside
        y = np.where(axis, b * np.sqrt(np.maximum(0.0, 1.0 - (x / a) ** 2)), y)
        x = np.where(np.isfinite(x), x, 0.0)
        y = np.where(np.isfinite(y), np.minimum(y, b), b)
        dist = np.hypot(q[:, 0] - x, q[:, 1] - y)
        return np.where(inside, -dist, dist)

    def ray(self, o: np.ndarray, d: np.ndarray, r_max: float) -> np.ndarray:
        """An affine map turns the ellipse into the unit circle; the ray parameter is kept."""
        d = np.atleast_2d(d)
        ol = self._local(np.asarray(o, float))[0] / (self.a, self.b)
        dl = (d @ _rot(self.angle)) / (self.a, self.b)
        A = np.sum(dl * dl, axis=1)
        B = dl @ ol
        C = float(ol @ ol) - 1.0
        disc = B * B - A * C
        out = np.full(len(d), np.inf)
        ok = disc >= 0
        sq = np.sqrt(np.where(ok, disc, 0.0))
        t1 = (-B - sq) / A
        t2 = (-B + sq) / A
        t = np.where(t1 >= 0, t1, np.where(t2 >= 0, 0.0 if C <= 0 else np.inf, np.inf))
        hit = ok & (t <= r_max)
        out[hit] = t[hit]
        return out

    def outline(self, n: int = 64) -> np.ndarray:
        a = np.linspace(0, 2 * math.pi, n, endpoint=False)
        pts = np.c_[self.a * np.cos(a), self.b * np.sin(a)] @ _rot(self.angle).T
        return pts + (self.cx, self.cy)

    def bounding_radius(self) -> float:
        return max(self.a, self.b)

    @property
    def centre(self) -> tuple[float, float]:
        return (self.cx, self.cy)


@dataclass(frozen=True)
class PolygonObs:
    """Convex polygon; ``vertices`` ((x, y), ...) in m, either orientation (stored counter-clockwise)."""

    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, float)
        area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
        if area2 < 0:
            object.__setattr__(self, "vertices", tuple(map(tuple, v[::-1].tolist())))

    @classmethod
    def ccw(cls, vertices: np.ndarray) -> PolygonObs:
        """A polygon from vertices (k, 2) already counter-clockwise (no orientation check)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "vertices", tuple(map(tuple, np.asarray(vertices, float).tolist())))
        return obj

    def _v(self) -> np.ndarray:
        return np.asarray(self.vertices, float)

    def distance(self, p: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(p)
        v = self._v()
        w = np.roll(v, -1, axis=0)
        e = w - v  # (m, 2)
        rel = p[:, None, :] - v[None, :, :]  # (k, m, 2)
        t = np.clip(np.sum(rel * e, axis=2) / np.sum(e * e, axis=1), 0.0, 1.0)
        near = v[None] + t[..., None] * e[None]
        d = np.min(np.hypot(*(p[:, None, :] - near).transpose(2, 0, 1)), axis=1)
        cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
        inside = np.all(cross >= 0, axis=1)
        return np.where(inside, -d, d)

    def ray(self, o: np.ndarray, d: np.ndarray, r_max: float) -> np.ndarray:
        """Cyrus–Beck clipping against the edges' half-planes."""
        d = np.atleast_2d(d)
        o = np.asarray(o, float)
        v = self._v()
        e = np.roll(v, -1, axis=0) - v
        nrm = np.c_[e[:, 1], -e[:, 0]]  # outward normals (counter-clockwise polygon)
        num = np.sum(nrm * (v - o), axis=1)  # (m,) n·(v - o): >= 0 when o is inside that half-plane
        den = d @ nrm.T  # (k, m)
        t_in = np.zeros(len(d))
        t_out = np.full(len(d), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num[None, :] / den
        entering = den < 0
        leaving = den > 0
        parallel_out = (den == 0) & (num[None, :] < 0)
        t_in = np.max(np.where(entering, t, -np.inf), axis=1, initial=0.0)
        t_out = np.min(np.where(leaving, t, np.inf), axis=1, initial=np.inf)
        hit = (t_in <= t_out) & ~np.any(parallel_out, axis=1) & (t_in <= r_max)
        out = np.full(len(d), np.inf)
        out[hit] = t_in[hit]
        return out

    def outline(self, n: int = 0) -> np.ndarray:
        return self._v()

    def bounding_radius(self) -> float:
        v = self._v()
        return float(np.max(np.hypot(*(v - v.mean(axis=0)).T)))

    @property
    def centre(self) -> tuple[float, float]:
        c = self._v().mean(axis=0)
        return (float(c[0]), float(c[1]))


Obstacle = CircleObs | EllipseObs | PolygonObs


def ray_dirs(n_rays: int, angle0: float = 0.0) -> np.ndarray:
    """Unit directions (n_rays, 2) of the sensor's rays, angle0 + 2π·k/n_rays."""
    a = angle0 + 2.0 * math.pi * np.arange(n_rays) / n_rays
    return np.c_[np.cos(a), np.sin(a)]


def scan(origin: ArrayLike, obstacles: Sequence[Obstacle], radius: float, n_rays: int,
         angle0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The range sensor: for each ray the distance to the first obstacle point within ``radius``
    (``inf`` if none) and which obstacle it hit (−1 if none). Shapes (n_rays,), (n_rays,)."""
    o = np.asarray(origin, float)
    d = ray_dirs(n_rays, angle0)
    best = np.full(n_rays, np.inf)
    who = np.full(n_rays, -1)
    for j, ob in enumerate(obstacles):
        t = ob.ray(o, d, radius)
        closer = t < best
        best[closer] = t[closer]
        who[closer] = j
    return best, who


def hit_points(origin: ArrayLike, ranges: np.ndarray, angle0: float = 0.0) -> np.ndarray:
    """Ray hits as points (n_rays, 2); NaN where a ray saw nothing."""
    d = ray_dirs(len(ranges), angle0)
    r = np.where(np.isfinite(ranges), ranges, np.nan)
    return np.asarray(origin, float) + d * r[:, None]


def clearances(p: np.ndarray, obstacles: Sequence[Obstacle]) -> np.ndarray:
    """Signed clearance of each point to each obstacle, (k, m) m."""
    p = np.atleast_2d(p)
    if not obstacles:
        return np.zeros((len(p), 0))
    return np.stack([ob.distance(p) for ob in obstacles], axis=1)


def gap_between(a: Obstacle, b: Obstacle, n: int = 720) -> float:
    """The free distance between two convex obstacles (m), 0 if they overlap: the minimum over a's
    outline (``n`` points) of the signed distance to b, clipped at 0 (accurate to the outline step)."""
    return max(0.0, float(np.min(b.distance(dense_outline(a, n)))))


def dense_outline(a: Obstacle, n: int) -> np.ndarray:
    """About ``n`` boundary points of any obstacle (polygons: along every edge, not just vertices)."""
    return a.outline(n) if not isinstance(a, PolygonObs) else _dense(a, n)


def _dense(p: PolygonObs, n: int) -> np.ndarray:
    v = p._v()
    w = np.roll(v, -1, axis=0)
    k = max(2, n // len(v))
    s = np.linspace(0, 1, k, endpoint=False)
    return np.concatenate([v[i] + s[:, None] * (w[i] - v[i]) for i in range(len(v))])
