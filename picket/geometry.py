"""Pure planar geometry shared by the world and the agents.

Units: metres. Points are numpy arrays of shape (2,); batches (m, 2).
A *curve* S (thesis Ch. 3-6) is parametrised by arc length ``s`` in [0, L]:
``F(s)`` is ``curve.point(s)`` and the curvilinear coordinate ``c(P)`` is ``curve.project(P)``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

TAU = 2.0 * math.pi


def pair(p: Sequence[float]) -> tuple[float, float]:
    """A point (x, y) given as any sequence (a scenario's tuple, a caller's list), as a tuple."""
    return (p[0], p[1])


class Curve(Protocol):
    @property
    def length(self) -> float: ...
    @property
    def closed(self) -> bool: ...

    def point(self, s: float | np.ndarray) -> np.ndarray: ...
    def project(self, p: np.ndarray) -> float: ...
    def crossing(self, x0: np.ndarray, x1: np.ndarray) -> tuple[float, float] | None: ...


def _seg_seg(p: np.ndarray, r: np.ndarray, q: np.ndarray, sv: np.ndarray) -> tuple[float, float] | None:
    """Intersection of p + t r and q + u sv, t,u in [0,1]. Returns (t, u) or None."""
    den = r[0] * sv[1] - r[1] * sv[0]
    if abs(den) < 1e-15:
        return None
    qp = q - p
    t = (qp[0] * sv[1] - qp[1] * sv[0]) / den
    u = (qp[0] * r[1] - qp[1] * r[0]) / den
    if -1e-12 <= t <= 1 + 1e-12 and -1e-12 <= u <= 1 + 1e-12:
        return min(max(t, 0.0), 1.0), min(max(u, 0.0), 1.0)
    return None


@dataclass(frozen=True)
class Polyline:
    """A polyline S through ``vertices`` (m >= 2, shape (m, 2)); a straight segment when m == 2."""

    vertices: tuple[tuple[float, float], ...]
    closed: bool = False
    _v: np.ndarray = field(init=False, repr=False, compare=False)
    _cum: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 2:
            raise ValueError("a polyline needs at least two 2-D vertices")
        seg = np.linalg.norm(np.diff(v, axis=0), axis=1)
        if np.any(seg <= 0):
            raise ValueError("polyline vertices must be distinct")
        object.__setattr__(self, "_v", v)
        object.__setattr__(self, "_cum", np.concatenate([[0.0], np.cumsum(seg)]))

    @property
    def length(self) -> float:
        return float(self._cum[-1])

    def point(self, s: float | np.ndarray) -> np.ndarray:
        """F(s): the point at arc length s (clipped to [0, L]). Shape (2,) or (m, 2)."""
        sa = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        v = self._v
        if len(v) == 2:  # a straight segment: the same arithmetic without the search (hot path)
            return v[0] + (sa / self._cum[1])[..., None] * (v[1] - v[0])
        idx = np.clip(np.searchsorted(self._cum, sa, side="right") - 1, 0, len(self._v) - 2)
        a = self._v[idx]
        b = self._v[idx + 1]
        seg = self._cum[idx + 1] - self._cum[idx]
        w = ((sa - self._cum[idx]) / seg)[..., None]
        out = a + w * (b - a)
        return out

    def project(self, p: np.ndarray) -> float:
        """c(P): arc length of the point of S nearest to p."""
        p = np.asarray(p, dtype=float)
        best, best_s = math.inf, 0.0
        for i in range(len(self._v) - 1):
            a, b = self._v[i], self._v[i + 1]
            d = b - a
            t = float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0))
            q = a + t * d
            dist = float(np.hypot(*(p - q)))
            if dist < best:
                best, best_s = dist, float(self._cum[i] + t * (self._cum[i + 1] - self._cum[i]))
        return best_s

    def crossing(self, x0: np.ndarray, x1: np.ndarray) -> tuple[float, float] | None:
        """First crossing of the motion x0 -> x1 with S: (tau in [0,1], s) or None."""
        r = np.asarray(x1, float) - np.asarray(x0, float)
        best: tuple[float, float] | None = None
        for i in range(len(self._v) - 1):
            a, b = self._v[i], self._v[i + 1]
            hit = _seg_seg(np.asarray(x0, float), r, a, b - a)
            if hit is None:
                continue
            t, u = hit
            s = float(self._cum[i] + u * (self._cum[i + 1] - self._cum[i]))
            if best is None or t < best[0]:
                best = (t, s)
        return best


def _line_circle(center: tuple[float, float], radius: float, x0: np.ndarray, x1: np.ndarray
                 ) -> tuple[float, float] | None:
    """Parameters t1 <= t2 where the line x0 + t (x1 − x0) meets the circle, or None."""
    p0 = np.asarray(x0, float) - np.asarray(center, float)
    d = np.asarray(x1, float) - np.asarray(x0, float)
    a = float(d @ d)
    if a == 0:
        return None
    b = 2.0 * float(p0 @ d)
    cc = float(p0 @ p0) - radius**2
    disc = b * b - 4 * a * cc
    if disc < 0:
        return None
    sq = math.sqrt(disc)
    return ((-b - sq) / (2 * a), (-b + sq) / (2 * a))


@dataclass(frozen=True)
class Arc:
    """A circular arc of ``radius`` about ``center`` from angle ``theta0`` to ``theta1`` (rad).

    Counter-clockwise when theta1 > theta0, clockwise otherwise. ``|theta1 - theta0| <= 2 pi``.
    """

    center: tuple[float, float]
    radius: float
    theta0: float
    theta1: float

    def __post_init__(self) -> None:
        if self.radius <= 0:
            raise ValueError("arc radius must be > 0")
        if not 0 < abs(self.theta1 - self.theta0) <= TAU + 1e-12:
            raise ValueError("arc angle span must be in (0, 2 pi]")

    closed = False

    @property
    def _sign(self) -> float:
        return 1.0 if self.theta1 > self.theta0 else -1.0

    @property
    def length(self) -> float:
        return float(self.radius * abs(self.theta1 - self.theta0))

    def angle(self, s: float | np.ndarray) -> np.ndarray:
        return self.theta0 + self._sign * np.asarray(s, dtype=float) / self.radius

    def point(self, s: float | np.ndarray) -> np.ndarray:
        sa = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        th = self.angle(sa)
        c = np.asarray(self.center, float)
        return c + self.radius * np.stack([np.cos(th), np.sin(th)], axis=-1)

    def s_of_angle(self, th: float) -> float | None:
        """Arc length of the point at polar angle th, or None if it is not on the arc."""
        d = (self._sign * (th - self.theta0)) % TAU
        span = abs(self.theta1 - self.theta0)
        if d <= span + 1e-12:
            return float(min(d, span) * self.radius)
        if TAU - d < 1e-12:  # numerically at theta0
            return 0.0
        return None

    def project(self, p: np.ndarray) -> float:
        c = np.asarray(self.center, float)
        q = np.asarray(p, float) - c
        th = math.atan2(q[1], q[0])
        s = self.s_of_angle(th)
        if s is not None:
            return s
        ends = [0.0, self.length]
        return min(ends, key=lambda e: float(np.hypot(*(self.point(e) - np.asarray(p, float)))))

    def crossing(self, x0: np.ndarray, x1: np.ndarray) -> tuple[float, float] | None:
        roots = _line_circle(self.center, self.radius, x0, x1)
        if roots is None:
            return None
        p0 = np.asarray(x0, float) - np.asarray(self.center, float)
        d = np.asarray(x1, float) - np.asarray(x0, float)
        for t in roots:
            if -1e-12 <= t <= 1 + 1e-12:
                q = p0 + t * d
                s = self.s_of_angle(math.atan2(q[1], q[0]))
                if s is not None:
                    return (min(max(t, 0.0), 1.0), s)
        return None


@dataclass(frozen=True)
class Circle(Arc):
    """A full circle (closed S, the siege ring of Ch. 5-6), arc length from ``theta0`` ccw."""

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0
    theta0: float = 0.0
    theta1: float = TAU

    closed = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta1", self.theta0 + TAU)
        Arc.__post_init__(self)


# --------------------------------------------------------------------------- regions


@dataclass(frozen=True)
class ConvexPolygon:
    """A convex polygon (vertices ccw or cw, shape (m, 2))."""

    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
            raise ValueError("a polygon needs at least three 2-D vertices")
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        if not (np.all(cross >= -1e-12) or np.all(cross <= 1e-12)):
            raise ValueError("polygon is not convex")

    def _v(self) -> np.ndarray:
        v = np.asarray(self.vertices, float)
        area2 = float(np.sum(v[:, 0] * np.roll(v, -1, axis=0)[:, 1] - np.roll(v, -1, axis=0)[:, 0] * v[:, 1]))
        return v if area2 > 0 else v[::-1]

    def contains(self, p: np.ndarray, tol: float = 1e-9) -> bool:
        v = self._v()
        e = np.roll(v, -1, axis=0) - v
        q = np.asarray(p, float) - v
        return bool(np.all(e[:, 0] * q[:, 1] - e[:, 1] * q[:, 0] >= -tol))

    def project_inside(self, p: np.ndarray) -> np.ndarray:
        """The nearest point of the polygon to p (p itself when inside)."""
        p = np.asarray(p, float)
        if self.contains(p):
            return p.copy()
        v = self._v()
        best, bq = math.inf, p
        for i in range(len(v)):
            a, b = v[i], v[(i + 1) % len(v)]
            d = b - a
            t = float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0, 1))
            q = a + t * d
            dist = float(np.hypot(*(p - q)))
            if dist < best:
                best, bq = dist, q
        return np.asarray(bq, float)

    def outline(self) -> np.ndarray:
        v = np.asarray(self.vertices, float)
        return np.vstack([v, v[:1]])

    def exit_param(self, x0: np.ndarray, x1: np.ndarray) -> float | None:
        """The τ in [0, 1] where the motion x0 -> x1 (x0 inside) leaves the polygon, or None."""
        v = self._v()
        x0 = np.asarray(x0, float)
        d = np.asarray(x1, float) - x0
        t_exit = math.inf
        for i in range(len(v)):
            a, b = v[i], v[(i + 1) % len(v)]
            e = b - a
            nrm = np.array([e[1], -e[0]])  # outward normal of a ccw polygon
            den = float(nrm @ d)
            num = float(nrm @ (a - x0))
            if den > 1e-15:
                t_exit = min(t_exit, num / den)
        if t_exit == math.inf or t_exit > 1.0:
            return None
        return max(0.0, t_exit)


@dataclass(frozen=True)
class Disk:
    center: tuple[float, float]
    radius: float

    def contains(self, p: np.ndarray, tol: float = 1e-9) -> bool:
        return float(np.hypot(*(np.asarray(p, float) - self.center))) <= self.radius + tol

    def project_inside(self, p: np.ndarray) -> np.ndarray:
        c = np.asarray(self.center, float)
        q = np.asarray(p, float) - c
        d = float(np.hypot(*q))
        if d <= self.radius:
            return np.asarray(p, float).copy()
        return c + q * (self.radius / d)

    def exit_param(self, x0: np.ndarray, x1: np.ndarray) -> float | None:
        """The τ in [0, 1] where the motion x0 -> x1 (x0 inside) leaves the disk, or None."""
        roots = _line_circle(self.center, self.radius, x0, x1)
        if roots is None or roots[1] > 1.0:
            return None
        return max(0.0, roots[1])

    def outline(self, m: int = 128) -> np.ndarray:
        th = np.linspace(0, TAU, m + 1)
        return np.asarray(self.center) + self.radius * np.stack([np.cos(th), np.sin(th)], axis=1)


# --------------------------------------------------------------------------- α, β and W


def alpha(x: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """α(x, P): Euclidean distance from the intruder at x (2,) to points P (m, 2) of S.

    R is convex, so the straight segment L(x, P) lies in R (thesis Ch. 3, §3.2). Shape (m,).
    """
    d = np.asarray(pts, float) - np.asarray(x, float)
    return np.hypot(d[..., 0], d[..., 1])


def along(cs: np.ndarray, s: np.ndarray, length: float, closed: bool) -> np.ndarray:
    """|c_j - s| along S for robots cs (n,) and points s (m,): shape (m, n). Wraps when closed."""
    d = np.abs(np.asarray(s, float)[:, None] - np.asarray(cs, float)[None, :])
    if closed:
        d = np.minimum(d, length - d)
    return d


def beta(cs: np.ndarray, s: np.ndarray, k: int, length: float, closed: bool = False) -> np.ndarray:
    """β(t, P) at points s (m,): distance along S from P to the k-th closest robot (Ch. 3: k=1;
    Ch. 4, §4.2). ``cs`` (n,) robot coordinates. Shape (m,).

    On an open S the k closest robots of a point are among the k on either side of it in arc
    length order, so each point looks at 2k robots: O(m (log n + k)) instead of the (m, n) table
    of :func:`beta_dense`. The same differences are taken and float subtraction is monotone, so
    the result is bit-equal to it (tests/core/test_geometry.py)."""
    n = len(cs)
    if closed or not 1 <= k <= n:
        return beta_dense(cs, s, k, length, closed)
    c = np.sort(np.asarray(cs, float))
    s = np.asarray(s, float)
    pad = np.full(k, np.inf)
    cp = np.concatenate([-pad, c, pad])  # sentinels: never among the k closest while n >= k
    win = np.searchsorted(c, s)[:, None] + np.arange(2 * k)[None, :]  # cp[idx .. idx+2k-1]
    d = np.abs(s[:, None] - cp[win])
    if k == 1:
        return d.min(axis=1)
    return np.partition(d, k - 1, axis=1)[:, k - 1]


def beta_dense(cs: np.ndarray, s: np.ndarray, k: int, length: float, closed: bool = False) -> np.ndarray:
    """:func:`beta` from the whole (m, n) table of distances along S (and on a closed S)."""
    d = along(cs, s, length, closed)
    if k == 1:
        return d.min(axis=1)
    return np.partition(d, k - 1, axis=1)[:, k - 1]


@functools.lru_cache(maxsize=64)
def _grid(length: float, step: float) -> np.ndarray:
    g = np.linspace(0.0, length, max(2, int(math.ceil(length / step)) + 1))
    g.setflags(write=False)
    return g


def sample_s(length: float, step: float, extra: np.ndarray | None = None) -> np.ndarray:
    """Arc lengths sampling [0, L] at spacing <= step, both ends included, plus ``extra`` points
    (appended, not sorted; duplicates are harmless for a sup)."""
    s = _grid(float(length), float(step))
    if extra is not None and len(extra):
        s = np.concatenate([s, np.clip(np.asarray(extra, float), 0.0, length)])
    return s


def candidate_points(cs: np.ndarray, k: int, length: float) -> np.ndarray:
    """Points where the sup of (3.9)/(4.11) sits under V_I >= V_R: P1, P2 and the midpoints
    (c_i + c_{i+k}) / 2 of the robots (the D points of (3.13)/(4.13))."""
    c = np.sort(np.asarray(cs, float))
    mids = (c[:-k] + c[k:]) / 2.0 if len(c) > k else np.empty(0)
    return np.concatenate([[0.0, length], mids, c])


def threat(curve: Curve, cs: np.ndarray, x: np.ndarray, ratio: float, k: int, step: float
           ) -> tuple[float, float]:
    """W of (3.9)/(4.11): sup over P in S of β(t,P) − α(x_I,P)·V_R/V_I, and its arg-sup s.

    ``ratio`` = V_R / V_I. The sup is evaluated on a sampling of S at spacing ``step`` (m) plus
    the candidate points (ends and robot midpoints), so it is exact under V_I >= V_R.
    Also the left-hand side of conditions (3.7) and (4.9) when evaluated at t0.
    """
    extra = candidate_points(cs, k, curve.length) if not curve.closed else np.asarray(cs, float)
    s = sample_s(curve.length, step, extra)
    f = beta(cs, s, k, curve.length, curve.closed) - ratio * alpha(x, curve.point(s))
    j = int(np.argmax(f))
    return float(f[j]), float(s[j])


def kth_margin(cs: np.ndarray, s: float, k: int, eps: float, length: float, closed: bool = False
               ) -> tuple[float, list[int]]:
    """Interception margin at a crossing at arc length s: ε − (distance of the k-th closest robot),
    and the 1-based indices of the robots within ε. Intercepted (Def. 3.1 / 4.1) iff margin >= 0."""
    d = along(np.asarray(cs, float), np.asarray([s]), length, closed)[0]
    kth = float(np.sort(d)[k - 1])
    within = [int(i) + 1 for i in np.nonzero(d <= eps + 1e-12)[0]]
    return eps - kth, within


# --------------------------------------------------------------------------- the cell condition


def cells_at(cs: np.ndarray, length: float) -> list[tuple[float, float]]:
    """Voronoi cells of the robots on S, as arc-length intervals [a_i, b_i] (n entries): the
    sub-segments S_i^- ∪ S_i^+ of (3.4)."""
    c = np.sort(np.asarray(cs, float))
    mids = (c[:-1] + c[1:]) / 2.0
    a = np.concatenate([[0.0], mids])
    b = np.concatenate([mids, [length]])
    return [(float(x), float(y)) for x, y in zip(a, b)]


def cell_bounds(curve: Curve, cell: tuple[float, float], x: np.ndarray, ratio: float, step: float
                ) -> tuple[float, float]:
    """L_i(x) = max_s (s − g(s)) and U_i(x) = min_s (s + g(s)) over s in the cell, with
    g(s) = α(x, F(s))·V_R/V_I. A robot at p covers every point of its cell against a straight
    run of the intruder iff G_i(p; x) = max(p − U_i, L_i − p) <= ε."""
    a, b = cell
    m = max(2, int(math.ceil((b - a) / step)) + 1)
    s = np.linspace(a, b, m)
    g = ratio * alpha(x, curve.point(s))
    return float(np.max(s - g)), float(np.min(s + g))


def cell_diameter(curve: Curve, cell: tuple[float, float], ratio: float, step: float) -> float:
    """D_i = max over s < s' in the cell of (s' − s) − (V_R/V_I)·|F(s') − F(s)|: the largest
    L_i(x) − U_i(x) over every intruder position x in R (the triangle inequality makes the chord
    the smallest α(x,s) + α(x,s'), reached on the chord, which lies in R by convexity)."""
    a, b = cell
    m = max(2, int(math.ceil((b - a) / step)) + 1)
    s = np.linspace(a, b, m)
    p = curve.point(s)
    chord = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    arc = s[None, :] - s[:, None]
    return float(np.max(np.where(arc >= 0, arc - ratio * chord, -np.inf)))


def cell_condition(curve: Curve, cs: np.ndarray, x: np.ndarray, ratio: float, eps: float,
                   v_r: float, dt: float, step: float = 0.02) -> dict[str, Any]:
    """picket's sufficient condition (C) for the ``cell_guard`` law (docs/results/intercept.md):
    with the cells I_i fixed at t0 and δ = V_R·dt, for every robot i

        max(G_i(c_i(t0); x_I(t0)), D_i/2 + δ) + 2δ <= ε.

    Returns {"holds", "worst" (the largest left-hand side), "per_robot": [...]}.
    """
    delta = v_r * dt
    per: list[dict[str, Any]] = []
    for i, cell in enumerate(cells_at(cs, curve.length)):
        lo, up = cell_bounds(curve, cell, x, ratio, step)
        ci = float(np.sort(np.asarray(cs, float))[i])
        g0 = max(ci - up, lo - ci)
        d = cell_diameter(curve, cell, ratio, step)
        per.append({"cell": cell, "G0": g0, "D": d, "lhs": max(g0, d / 2 + delta) + 2 * delta})
    worst = max(p["lhs"] for p in per)
    return {"holds": bool(worst <= eps), "worst": worst, "eps": eps, "delta": delta, "per_robot": per}
