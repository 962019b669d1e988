"""The siege ring of thesis Ch. 5–6 (``shared/spec/chapters.md``) as pure geometry.

The ring S is a circle of radius r about ``center``, split at P1 (polar angle ``theta_p1``) and
its antipode P2 into two halves of length L = π·r: S1 from P1 to P2 and S2 from P2 back to P1,
both anticlockwise. One global coordinate ``s ∈ [0, 2L)`` runs anticlockwise from P1 (S1 is
[0, L], S2 is [L, 2L]); on a half, the half coordinate runs from its start (P1 on S1, P2 on S2),
σ = s − L on S2 — the coordinate the thesis's (5.19) is written in. Robots 1..m1 stand on S1,
m1+1..n on S2, ordered by s; they never leave their half (each group guards one section).

The intruders' distance function g(P) replaces α(x_I, P) of Ch. 5 for several intruders
(:data:`ETA_MODES`): ``thesis`` is the weighted mean η of (6.7)–(6.9), ``nearest`` the worst case
min_k α_k, ``half`` (6.9) with every ψ_k frozen at 1/2 (monotone in each α_k: the ablation of ψ).
Under V_I ≥ V_R all are 1-Lipschitz along S (α_k ≤ D_R), so the sup of (5.8)/(6.12) over a
half-cell sits at its far end and the closed forms (5.18)–(5.19)/(6.23)–(6.24) are exact.

:func:`w_rises` measures the Lyapunov claim of the proofs ((3.11)/(5.14): W never rises) on a
series of W values. Units: metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike

from picket.geometry import Arc, Circle, alpha, pair

#: The readings of the intruders' distance g(P) (``robots.eta``), see :func:`eta`.
Mode = Literal["thesis", "nearest", "half"]
ETA_MODES: tuple[str, ...] = get_args(Mode)

#: The control laws of the siege ring (agents/intercept/siege.py), by their registry names.
LAW_NAMES = frozenset({"siege_simplified", "siege_general"})


@dataclass(frozen=True)
class Ring:
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 10.0
    theta_p1: float = 0.0  # rad, polar angle of P1

    def __post_init__(self) -> None:
        if not self.radius > 0:
            raise ValueError("ring radius must be > 0")

    @property
    def L(self) -> float:
        """Length of each half, π·r (m)."""
        return math.pi * self.radius

    @property
    def circumference(self) -> float:
        return 2.0 * math.pi * self.radius

    @property
    def circle(self) -> Circle:
        """The whole ring as a closed curve with the global coordinate s."""
        return Circle(pair(self.center), self.radius, self.theta_p1)

    def half(self, h: int) -> Arc:
        """Half h (1: S1 from P1, 2: S2 from P2) as an arc with the half coordinate."""
        if h not in (1, 2):
            raise ValueError("half is 1 or 2")
        t0 = self.theta_p1 + (0.0 if h == 1 else math.pi)
        return Arc(pair(self.center), self.radius, t0, t0 + math.pi)

    def point(self, s: float | np.ndarray) -> np.ndarray:
        """Points (…, 2) of the ring at global coordinates s (m)."""
        th = self.theta_p1 + np.asarray(s, float) / self.radius
        return np.asarray(self.center) + self.radius * np.stack([np.cos(th), np.sin(th)], axis=-1)

    def coord(self, p: np.ndarray) -> float:
        """Global coordinate s ∈ [0, 2L) of the ring point nearest to p (its radial projection)."""
        q = np.asarray(p, float) - np.asarray(self.center, float)
        th = math.atan2(q[1], q[0]) - self.theta_p1
        return float((th % (2.0 * math.pi)) * self.radius)

    def dist(self, a: float | np.ndarray, b: float | np.ndarray) -> np.ndarray:
        """Distance along the ring between global coordinates (the shorter way round)."""
        d = np.abs(np.asarray(a, float) - np.asarray(b, float)) % self.circumference
        return np.minimum(d, self.circumference - d)

    def inside(self, p: np.ndarray) -> bool:
        return float(np.hypot(*(np.asarray(p, float) - np.asarray(self.center)))) < self.radius

    def exit_fraction(self, p0: np.ndarray, p1: np.ndarray) -> float | None:
        """The fraction τ ∈ [0, 1] of the segment p0 → p1 (p0 inside) at which it meets the ring,
        or None if p1 is still inside."""
        c = np.asarray(self.center, float)
        d = np.asarray(p1, float) - np.asarray(p0, float)
        f = np.asarray(p0, float) - c
        a, b, cc = float(d @ d), 2.0 * float(f @ d), float(f @ f) - self.radius ** 2
        if cc >= 0.0:
            return 0.0
        if a <= 0.0 or a + b + cc < 0.0:
            return None
        return float((-b + math.sqrt(max(0.0, b * b - 4 * a * cc))) / (2 * a))


def eta(x: np.ndarray, pts: np.ndarray, mode: Mode, d_r: float) -> np.ndarray:
    """The intruders' distance to points P of S, shape (k,), for intruders x (m, 2), points (k, 2).

    ``thesis``: η(P) = Σ_k ψ_k α_k(P) / m with ψ_k = 1 − α_k(P) / D_R, eqs. (6.7)–(6.9) (ψ clipped
    to [0, 1]); ``nearest``: min_k α_k(P); ``half``: (6.9) with ψ_k ≡ 1/2, Σ_k α_k(P) / (2m) —
    increasing in every α_k, unlike ψ_k α_k (for one intruder α/2; D_R unused). With one intruder
    ``nearest`` is α of Ch. 5."""
    x = np.asarray(x, float).reshape(-1, 2)
    a = np.stack([alpha(xk, pts) for xk in x])  # (m, k)
    if mode == "nearest":
        return a.min(axis=0)
    if mode == "half":
        return a.sum(axis=0) / (2.0 * len(x))
    if mode == "thesis":
        psi = np.clip(1.0 - a / d_r, 0.0, 1.0)
        return (psi * a).sum(axis=0) / len(x)
    raise ValueError(f"unknown eta mode {mode!r}")


def half_cell_ends(cs: Sequence[float], i: int, length: float) -> tuple[float, float]:
    """D_i^- and D_i^+ of (5.16)–(5.17)/(6.21)–(6.22) in the half coordinate: the midpoints with
    the neighbours on the same half, the half's start (P1 on S1, P2 on S2) for its first robot
    and its end for its last. ``cs`` the half's robot coordinates (sorted), ``i`` 0-based."""
    d_m = 0.0 if i == 0 else (cs[i - 1] + cs[i]) / 2.0
    d_p = length if i == len(cs) - 1 else (cs[i] + cs[i + 1]) / 2.0
    return d_m, d_p


def h_numbers(ring: Ring, h: int, cs: Sequence[float], i: int, x: np.ndarray, ratio: float,
              mode: Mode, d_r: float) -> tuple[float, float, float, float]:
    """(H_i^-, H_i^+, D_i^-, D_i^+) of (5.18)/(5.19), with η for α as in (6.23)/(6.24):
    H_i^- = (c_i − c(D_i^-)) − g(D_i^-)·V_R/V_I, H_i^+ = (c(D_i^+) − c_i) − g(D_i^+)·V_R/V_I,
    the half-gaps (c_i − c_{i−1})/2 and (c_{i+1} − c_i)/2 (the typo c_{i+k} read c_{i+1}), and the
    distances to the half's ends for its first and last robots. Half coordinates, m."""
    arc = ring.half(h)
    d_m, d_p = half_cell_ends(cs, i, arc.length)
    g = eta(x, arc.point(np.array([d_m, d_p])), mode, d_r)
    return (cs[i] - d_m) - ratio * float(g[0]), (d_p - cs[i]) - ratio * float(g[1]), d_m, d_p


def max_h(ring: Ring, s: Sequence[float] | np.ndarray, m1: int, x: np.ndarray, ratio: float, mode: Mode,
          d_r: float) -> float:
    """max 𝓗 of (5.22) (Theorem 5.2) over every robot of both halves; ``s`` (n,) global
    coordinates sorted (robots 1..m1 on S1). The condition holds at t0 when max 𝓗 ≤ ε."""
    best = -math.inf
    for h, cs in ((1, list(s[:m1])), (2, [v - ring.L for v in s[m1:]])):
        for i in range(len(cs)):
            hm, hp, _, _ = h_numbers(ring, h, cs, i, x, ratio, mode, d_r)
            best = max(best, hm, hp)
    return best


def ring_threat(ring: Ring, s: ArrayLike, m1: int, x: np.ndarray, ratio: float, mode: Mode,
                d_r: float, step: float = 0.02, within_half: bool = True) -> tuple[float, float]:
    """W of (5.10)/(6.14): sup over P ∈ S of ξ(P) − g(P)·V_R/V_I, and its arg-sup (global s).

    ξ(P) is the distance along S to the closest robot — on P's own half when ``within_half``
    (the robots guard their own section: the form the laws and (5.22) use), else the closest robot
    on the whole ring (Def. 5.1's interception). Sampled at ``step`` m plus the half-cell ends."""
    s = np.asarray(s, float)
    if not within_half:
        grid = np.linspace(0.0, ring.circumference, max(2, int(math.ceil(ring.circumference / step)) + 1))[:-1]
        pts = np.concatenate([grid, s, (s[1:] + s[:-1]) / 2.0, [0.0, ring.L]])
        f = ring.dist(pts[:, None], s[None, :]).min(axis=1) - ratio * eta(x, ring.point(pts), mode, d_r)
        j = int(np.argmax(f))
        return float(f[j]), float(pts[j])
    best, arg = -math.inf, math.nan
    for h, cs in ((1, s[:m1]), (2, s[m1:] - ring.L)):  # each half with its own guards, ends included
        if not len(cs):
            continue
        grid = np.linspace(0.0, ring.L, max(2, int(math.ceil(ring.L / step)) + 1))
        pts = np.concatenate([grid, cs, (cs[1:] + cs[:-1]) / 2.0])
        f = np.abs(pts[:, None] - cs[None, :]).min(axis=1) - ratio * eta(x, ring.half(h).point(pts), mode, d_r)
        j = int(np.argmax(f))
        if f[j] > best:
            best, arg = float(f[j]), float(pts[j] + (0.0 if h == 1 else ring.L))
    return best, arg


@dataclass(frozen=True)
class WRises:
    """How a series of W values (m) breaks the proofs' claim that W never rises ((3.11)/(5.14)).

    rises: steps where W rose by more than the tolerance (per tick: grows like 1/dt when the
    robots chatter); largest, total: the largest one-step rise and the sum of them (m); climb: the
    largest net rise max_t (W(t) − min_{t' ≤ t} W(t')) (m), 0 for a non-increasing series — the
    figure to compare across dt (it converged at dt/5 and dt/25 on siege_one, docs/results/siege.md);
    first: index (into the series) of the first rise."""

    rises: int
    largest: float
    total: float
    climb: float
    first: int | None


def w_rises(series: Sequence[float], tol: float = 1e-9) -> WRises:
    """Rises of W over a run, ``series`` (T,) one W per tick in m. NaN entries (W not evaluated:
    before t0, after the intruder is done) are skipped: each value is compared with the last
    evaluated one, as the world's running count (world/intercept/sim.py: WorldCore.track_w) does."""
    rises, largest, total, climb, first = 0, 0.0, 0.0, 0.0, None
    last, low = math.nan, math.inf
    for i, w in enumerate(series):
        w = float(w)
        if math.isnan(w):
            continue
        if not math.isnan(last) and w - last > tol:
            rises += 1
            largest, total = max(largest, w - last), total + (w - last)
            first = i if first is None else first
        low = min(low, w)
        climb = max(climb, w - low)
        last = w
    return WRises(rises, largest, total, climb, first)
