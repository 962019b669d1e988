"""ε- and k-intercepting control laws (thesis Ch. 3-4) as pure functions.

Robot i (1-based, ordered along S) knows its own coordinate c_i, the coordinates c_j of its
neighbours |j - i| <= k (received over the link, possibly stale), the intruder position x_I (after
t0) and the curve S. Units: metres, m/s. ``ratio`` is V_R / V_I.

All four thesis laws share one construction. For k = 1 the sub-segments (4.5) reduce to (3.4),
the numbers (4.6) to (3.5), the points (4.13) to (3.13) and the H numbers (4.14) to (3.14) (with
the typo c_{i+k} -> c_{i+1} of (3.14) read as c_{i+1}).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from picket.geometry import Curve, alpha, cell_bounds

#: Command flag: the robot yields to a neighbour it touches (k-intercepting closers, eq. 4.7).
FLAG_COMPLIANT = 1


@dataclass(frozen=True)
class InterceptInput:
    """What robot i knows at one tick.

    i: own index (1-based); n: team size; k: k of k-intercepting (1 for ε-intercepting);
    c: coordinates c_j (m) it knows, keyed by index, own included; x_i: intruder (2,) m;
    v_r, v_i: speed bounds (m/s); sup_step: spacing (m) of the sampling that evaluates a sup.
    """

    i: int
    n: int
    k: int
    c: Mapping[int, float]
    x_i: tuple[float, float]
    v_r: float
    v_i: float
    sup_step: float = 0.02
    cell: tuple[float, float] | None = None  # fixed cell [a_i, b_i] (cell_guard law only)


@dataclass(frozen=True)
class LawOutput:
    """u (m/s) and the decision internals: M_i^- and M_i^+ (or H_i^∓), and where their sups sit."""

    u: float
    m_minus: float
    m_plus: float
    s_minus: float
    s_plus: float
    flags: int = 0
    role: str = "active"  # active | closer


def sub_segments(inp: InterceptInput, length: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """S_i^- and S_i^+ as arc-length intervals, eq. (3.4) for k = 1 and (4.5) in general.

    S_i^- = [ (c_i + c_{i-k})/2, (c_i + c_{i-k+1})/2 ]  (lower end P1 when i = k),
    S_i^+ = [ (c_i + c_{i+k-1})/2, (c_i + c_{i+k})/2 ]  (upper end P2 when i = n-k+1).
    On S_i^- robot i is the k-th closest robot, so β(t, P) = c_i − c(P) there (and c(P) − c_i on
    S_i^+). Valid for k <= i <= n-k+1.
    """
    i, k, n, c = inp.i, inp.k, inp.n, inp.c
    ci = c[i]
    lo_m = 0.0 if i == k else (ci + c[i - k]) / 2.0
    hi_m = (ci + c[i - k + 1]) / 2.0
    lo_p = (ci + c[i + k - 1]) / 2.0
    hi_p = length if i == n - k + 1 else (ci + c[i + k]) / 2.0
    return (lo_m, hi_m), (lo_p, hi_p)


def _sup_on(curve: Curve, ci: float, lo: float, hi: float, x: np.ndarray, ratio: float,
            step: float) -> tuple[float, float]:
    """sup over s in [lo, hi] of |c_i − s| − ratio·α(x, F(s)), on a sampling of spacing <= step
    with both ends included. Returns (value, arg-sup s)."""
    if hi < lo:
        lo, hi = hi, lo
    m = max(2, int(math.ceil((hi - lo) / step)) + 1) if hi > lo else 1
    s = np.linspace(lo, hi, m)
    f = np.abs(ci - s) - ratio * alpha(x, curve.point(s))
    j = int(np.argmax(f))
    return float(f[j]), float(s[j])


def _bang(m_minus: float, m_plus: float, v_r: float) -> float:
    """Eq. (3.6)/(4.8)/(3.15)/(4.15): towards the more dangerous side at full speed, 0 on a tie."""
    if m_minus < m_plus:
        return v_r
    if m_minus > m_plus:
        return -v_r
    return 0.0


def _closer(inp: InterceptInput) -> LawOutput | None:
    """Eq. (4.7): robots i < k move towards P2, robots i > n-k+1 towards P1, at V_R. They close
    up on robot k (resp. n-k+1) and yield to it on contact (flag COMPLIANT; the world keeps order)."""
    if inp.i < inp.k:
        return LawOutput(inp.v_r, math.nan, math.nan, math.nan, math.nan, FLAG_COMPLIANT, "closer")
    if inp.i > inp.n - inp.k + 1:
        return LawOutput(-inp.v_r, math.nan, math.nan, math.nan, math.nan, FLAG_COMPLIANT, "closer")
    return None


def k_general(inp: InterceptInput, curve: Curve) -> LawOutput:
    """k-intercepting, general law: sub-segments (4.5), M_i^± (4.6) with the sup evaluated
    numerically, commands (4.7)-(4.8). With k = 1 this is the ε-intercepting law (3.4)-(3.6)."""
    cl = _closer(inp)
    if cl is not None:
        return cl
    (lo_m, hi_m), (lo_p, hi_p) = sub_segments(inp, curve.length)
    x = np.asarray(inp.x_i, float)
    r = inp.v_r / inp.v_i
    ci = inp.c[inp.i]
    mm, sm = _sup_on(curve, ci, lo_m, hi_m, x, r, inp.sup_step)
    mp, sp = _sup_on(curve, ci, lo_p, hi_p, x, r, inp.sup_step)
    return LawOutput(_bang(mm, mp, inp.v_r), mm, mp, sm, sp)


def k_simplified(inp: InterceptInput, curve: Curve) -> LawOutput:
    """k-intercepting, simplified law under V_I >= V_R (Assumption 4.2): points D_i^± (4.13),
    numbers H_i^± (4.14), commands (4.7) and (4.15). With k = 1 this is (3.13)-(3.15).

    H_i^- = (c_i − c_{i−k})/2 − α(x_I, D_i^-)·V_R/V_I   (c_i − α(x_I, P1)·V_R/V_I when i = k),
    H_i^+ = (c_{i+k} − c_i)/2 − α(x_I, D_i^+)·V_R/V_I   (L − c_i − α(x_I, P2)·V_R/V_I when i = n−k+1).
    """
    cl = _closer(inp)
    if cl is not None:
        return cl
    i, k, n, c = inp.i, inp.k, inp.n, inp.c
    L = curve.length
    r = inp.v_r / inp.v_i
    x = np.asarray(inp.x_i, float)
    ci = c[i]
    d_m = 0.0 if i == k else (ci + c[i - k]) / 2.0
    d_p = L if i == n - k + 1 else (ci + c[i + k]) / 2.0
    a = alpha(x, curve.point(np.array([d_m, d_p])))
    h_m = (ci - d_m) - r * float(a[0])
    h_p = (d_p - ci) - r * float(a[1])
    return LawOutput(_bang(h_m, h_p, inp.v_r), h_m, h_p, d_m, d_p)


def eps_general(inp: InterceptInput, curve: Curve) -> LawOutput:
    """ε-intercepting, general law (3.4)-(3.6): the k = 1 case of :func:`k_general`."""
    if inp.k != 1:
        raise ValueError("eps_general is the k = 1 law")
    return k_general(inp, curve)


def eps_simplified(inp: InterceptInput, curve: Curve) -> LawOutput:
    """ε-intercepting, simplified law (3.13)-(3.15) under V_I >= V_R (Assumption 3.1)."""
    if inp.k != 1:
        raise ValueError("eps_simplified is the k = 1 law")
    return k_simplified(inp, curve)


def balanced(inp: InterceptInput, curve: Curve, dt: float) -> LawOutput:
    """Beyond the thesis: the *balanced* law (picket's own, documented in docs/results/intercept.md).

    Instead of running at full speed towards the worse side (3.6), robot i steers to the position
    p* of its responsibility interval [lo(S_i^-), hi(S_i^+)] that minimises its worst threat
    G(p) = max_s (|p − s| − α(x_I, F(s))·V_R/V_I), i.e. the point where the two sides balance,
    and moves there at up to V_R: u = clip((p* − c_i)/dt, ±V_R). A robot that is the closest to two
    dangerous points then holds the point between them instead of chattering or serving only one.
    """
    cl = _closer(inp)
    if cl is not None:
        return cl
    (lo_m, _), (_, hi_p) = sub_segments(inp, curve.length)
    x = np.asarray(inp.x_i, float)
    r = inp.v_r / inp.v_i
    m = min(401, max(2, int(math.ceil((hi_p - lo_m) / inp.sup_step)) + 1))
    s = np.linspace(lo_m, hi_p, m)
    g = r * alpha(x, curve.point(s))  # threat offsets at each s
    # G(p) = max_s |p - s| - g(s); evaluate on the same grid (p restricted to the interval).
    G = np.max(np.abs(s[:, None] - s[None, :]) - g[None, :], axis=1)
    j = int(np.argmin(G))
    # Ties: prefer the candidate nearest the current position (no needless motion).
    best = np.nonzero(G <= G[j] + 1e-12)[0]
    ci = inp.c[inp.i]
    p_star = float(s[best[np.argmin(np.abs(s[best] - ci))]])
    u = float(np.clip((p_star - ci) / dt, -inp.v_r, inp.v_r))
    gm = float(np.max((ci - s[s <= ci]) - g[s <= ci])) if np.any(s <= ci) else -math.inf
    gp = float(np.max((s[s >= ci] - ci) - g[s >= ci])) if np.any(s >= ci) else -math.inf
    return LawOutput(u, gm, gp, p_star, p_star)


def cell_guard(inp: InterceptInput, curve: Curve, dt: float) -> LawOutput:
    """Beyond the thesis: the *cell-guard* law (k = 1), picket's own, with a proved guarantee.

    Robot i keeps the cell I_i = [a_i, b_i] it had at t0 (its Voronoi cell, the union of S_i^- and
    S_i^+ of (3.4) at t0) for the whole run. With g(s) = α(x_I, F(s))·V_R/V_I it computes
    L_i = max_s (s − g(s)) and U_i = min_s (s + g(s)) over its cell, and steers at up to V_R to
    p* = the centre of [max(L_i, a_i), min(U_i, b_i)], where its worst threat
    G_i(p) = max(p − U_i, L_i − p) is smallest. p* moves at most V_R per second (L_i, U_i are
    V_R/V_I-Lipschitz in x_I), so the robot tracks it within V_R·dt; under condition (C) of
    :func:`picket.geometry.cell_condition` every crossing is ε-intercepted, whatever the intruder
    does (proof in docs/results/intercept.md). Robots never leave their cells, so never meet.
    ``m_minus``/``m_plus`` report L_i − c_i and c_i − U_i.
    """
    if inp.k != 1:
        raise ValueError("cell_guard is a k = 1 law")
    if inp.cell is None:
        raise ValueError("cell_guard needs the cell fixed at t0")
    a, b = inp.cell
    x = np.asarray(inp.x_i, float)
    lo, up = cell_bounds(curve, (a, b), x, inp.v_r / inp.v_i, inp.sup_step)
    lo2, up2 = max(lo, a), min(up, b)
    p_star = (lo2 + up2) / 2.0 if lo2 <= up2 else (lo + up) / 2.0
    p_star = min(max(p_star, a), b)
    ci = inp.c[inp.i]
    u = float(np.clip((p_star - ci) / dt, -inp.v_r, inp.v_r))
    return LawOutput(u, lo - ci, ci - up, p_star, p_star)
