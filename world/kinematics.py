"""Kinematics as pure functions ``(state, command, dt) -> state``. No Zenoh, no Rerun.

Units: metres, seconds, radians.
"""

from __future__ import annotations

import math

import numpy as np


def isotonic(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted isotonic regression (pool adjacent violators): the nearest non-decreasing
    sequence to ``values`` in the weighted L2 sense. Shapes (n,)."""
    v = [float(a) for a in values]
    w = [float(b) for b in weights]
    blocks: list[tuple[float, float, int]] = []  # (mean, weight, count)
    for x, wt in zip(v, w):
        blocks.append((x, wt, 1))
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            m2, w2, n2 = blocks.pop()
            m1, w1, n1 = blocks.pop()
            ww = w1 + w2
            blocks.append(((m1 * w1 + m2 * w2) / ww, ww, n1 + n2))
    out = []
    for m, _, n in blocks:
        out.extend([m] * n)
    return np.asarray(out, float)


#: Weight of a compliant robot in the order projection (it yields on contact).
COMPLIANT_WEIGHT = 1e-6


def curve_step(c: np.ndarray, u: np.ndarray, dt: float, v_max: float, length: float,
               compliant: np.ndarray | None = None, frozen: np.ndarray | None = None) -> np.ndarray:
    """Robots on an open curve S: ċ_i = u_i, |u_i| <= V_R (eqs. 3.2-3.3, 4.3-4.4), order kept (4.2).

    c (n,) arc lengths in [0, L], sorted; u (n,) commands in m/s (clipped to ±v_max); dt in s.
    The order 0 <= c_1 <= ... <= c_n <= L is kept by projecting the proposed positions onto the
    ordered set (weighted isotonic regression): robots that would pass each other meet at a common
    point instead. A ``compliant`` robot (k-intercepting closers, eq. 4.7) has a tiny weight, so it
    yields to a neighbour it touches instead of blocking it. ``frozen`` robots (failed) do not move
    and carry a huge weight. Returns the new c (n,).
    """
    c = np.asarray(c, float)
    n = len(c)
    uu = np.clip(np.asarray(u, float), -v_max, v_max)
    w = np.ones(n)
    if compliant is not None:
        w = np.where(np.asarray(compliant, bool), COMPLIANT_WEIGHT, w)
    if frozen is not None:
        fz = np.asarray(frozen, bool)
        uu = np.where(fz, 0.0, uu)
        w = np.where(fz, 1e9, w)
    p = np.clip(c + uu * dt, 0.0, length)
    if n > 1 and np.any(np.diff(p) < 0):
        p = isotonic(p, w)
    return np.clip(p, 0.0, length)


def unicycle_step(state: tuple[float, float, float], cmd: tuple[float, float], dt: float,
                  v_max: float, omega_max: float) -> tuple[float, float, float]:
    """Unicycle (eq. 7.2): ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω, with |v| <= v_max, |ω| <= ω_max.

    Exact integration over dt for constant (v, ω). state (x m, y m, θ rad); returns the same.
    """
    x, y, th = state
    v = float(np.clip(cmd[0], -v_max, v_max))
    w = float(np.clip(cmd[1], -omega_max, omega_max))
    if abs(w) < 1e-12:
        return (x + v * dt * math.cos(th), y + v * dt * math.sin(th), th)
    th1 = th + w * dt
    r = v / w
    return (x + r * (math.sin(th1) - math.sin(th)), y - r * (math.cos(th1) - math.cos(th)),
            math.atan2(math.sin(th1), math.cos(th1)))


def clip_speed(v: np.ndarray, v_max: float) -> np.ndarray:
    """Scale a planar velocity (2,) down to norm <= v_max (eq. 3.1). NaN/inf become 0."""
    v = np.asarray(v, float)
    if not np.all(np.isfinite(v)):
        return np.zeros(2)
    n = float(np.hypot(v[0], v[1]))
    return v * (v_max / n) if n > v_max else v


def point_step(x: np.ndarray, v: np.ndarray, dt: float, v_max: float) -> np.ndarray:
    """A point intruder: ẋ = v, |v| <= V_I (eq. 3.1). x (2,) m, v (2,) m/s. Returns x (2,)."""
    return np.asarray(x, float) + clip_speed(v, v_max) * dt


#: Relative tolerance on a commanded speed: float32 rounding of the wire format is ~6e-8.
SPEED_TOL = 1e-5


def impossible(value: float, limit: float) -> bool:
    """True when a commanded speed (m/s or rad/s) is beyond what the robot can do: |value| above
    ``limit`` by more than SPEED_TOL (relative). Our laws saturate at the limit; a command past it
    comes from a broken or hostile sender, and the world counts and drops it."""
    return abs(value) > limit * (1.0 + SPEED_TOL) + 1e-12
