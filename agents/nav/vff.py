"""Virtual source/sink force field (thesis Ch. 11): a pure control law, no Zenoh, no Rerun.

From one range scan (hit points ``hits`` (n_rays, 2) m, NaN = no hit):

- **sources** (11.4), (11.7): every visible point p repels the robot with ψ/d² along p → robot
  (q = q_ro, k_r = k_a, ψ of 11.9 factored out);
- **sinks** (11.3), (11.5), (11.6), (11.8): between two angularly consecutive visible obstacles whose
  facing ends ℘n^{j*}, ℘1^{j**} are at least 2√3·r apart (r the robot's circumradius; closer
  obstacles are one obstacle, Assumption 11.1), n − 1 virtual particles p_k = ℘n^{j*} + k·ℓ/n·(cos γ,
  sin γ), k = 1 … n − 1, on the segment between them, each attracting the robot with ψ/d̄² along
  robot → p_k (a gap whose free sweep seen from the robot is π or more gets none: its chord would
  cross in front of the robot);
- the resultant F = ψ0(F_r + F_a) (11.10), ψ0 = k·q_i·q_ro of (11.9), plus, as our documented
  extension, a goal attraction k_goal·(goal − robot)/|goal − robot| (k_goal = 0 reproduces the
  thesis). (11.11) reads |F| as a speed, so ψ0 carries length³ per sojourn interval: the thesis's
  ψ = 1 is 1 in its unit (dm³), and a scenario in dm sets psi0 = 1 dm³ = 10⁻³ m³. With ψ0 a
  length³ every reading but ``literal`` is unit-invariant (tests/kinds/nav/test_vff.py);
- the move (11.11): heading θ̂ = the angle of F, and a displacement |F| (m) over the next sojourn
  interval, bounded by (11.12)/(11.16) with d = inf d_i^j, the nearest visible point. Readings
  (``psi_rule``, one of PSI_RULES):
  ``"step"`` (default): |F| if |F| < d/2, else max(0, d/2 − ε) — the switch of (11.16) with its
  second branch read as the displacement (the proof's "at most half the distance to the nearest
  point, less ε"), so ε stays in the law and the law has one unit; nearer than 2ε the robot stands;
  ``"bound"``: min(|F|, max(0, d/2 − ε)) at every scan — Theorem 11.1's condition (11.12) as a
  bound on every move, not only past the switch;
  ``"half"``: min(|F|, d/2) — (11.16)'s switch as the bound, ε dropped (the earlier default);
  ``"literal"``: ψ = max(0, d/2 − ε) multiplying F_r + F_a as (11.16) is written: a length times
  1/length², so the move changes with the unit — kept to show it.
  When inf(d/2 − ε) < 0 (nearer than 2ε) no ψ ≥ 0 meets (11.12): the scan is flagged
  ``outside_11_12`` (Theorem 11.1 says nothing then). The robot's speed limit caps the
  displacement at v·T in every reading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.nav.laws import clusters

SQRT3 = math.sqrt(3.0)
#: readings of (11.16) (module docstring)
PSI_RULES = ("step", "bound", "half", "literal")


@dataclass(frozen=True)
class VffParams:
    """eps (m) ε; r (m) the robot's circumradius (11.3); n_particles n of (11.5); k_goal the goal
    term's weight (m per sojourn interval); psi_rule: one of PSI_RULES; psi0 (m³ per sojourn
    interval) the field's constant ψ of (11.9)."""

    eps: float
    r: float
    n_particles: int = 10
    k_goal: float = 0.0
    psi_rule: str = "step"
    psi0: float = 1.0

    @property
    def gap_min(self) -> float:
        """(11.3): obstacles closer than 2√3·r are one obstacle."""
        return 2.0 * SQRT3 * self.r


@dataclass
class VffStep:
    """heading (rad), length (m, the displacement over the next interval), the force parts (2,)
    each, the sink particles (k, 2), d_min (m), psi, whether (11.12) could be met, and the terms
    that sum to F_r (one per visible point) and F_a (one per particle), (k, 2) each."""

    heading: float
    length: float
    F_r: np.ndarray
    F_a: np.ndarray
    F_goal: np.ndarray
    particles: np.ndarray
    d_min: float
    psi: float
    outside_11_12: bool
    info: dict[str, Any] = field(default_factory=dict)
    terms_r: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    terms_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def inverse_square(d: np.ndarray) -> np.ndarray:
    """d/|d|³ row by row (k, 2) -> (k, 2); |d| floored at 1e-9 m."""
    r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    return d / r[:, None] ** 3


def repulsion_terms(robot: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(11.7) with ψ = 1, one term per visible point: (robot − p)/|robot − p|³, (k, 2)."""
    return inverse_square(robot - pts) if len(pts) else np.zeros((0, 2))


def attraction_terms(robot: np.ndarray, particles: np.ndarray) -> np.ndarray:
    """(11.8) with ψ = 1, one term per sink particle: (p − robot)/|p − robot|³, (k, 2)."""
    return inverse_square(particles - robot) if len(particles) else np.zeros((0, 2))


def repulsion(robot: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(11.4)/(11.7) with ψ = 1: Σ (robot − p)/|robot − p|³ over the visible points (k, 2)."""
    return np.sum(repulsion_terms(robot, pts), axis=0) if len(pts) else np.zeros(2)


def attraction(robot: np.ndarray, particles: np.ndarray) -> np.ndarray:
    """(11.6)/(11.8) with ψ = 1: Σ (p − robot)/|p − robot|³ over the sink particles (k, 2)."""
    return np.sum(attraction_terms(robot, particles), axis=0) if len(particles) else np.zeros(2)


def sink_particles(hits: np.ndarray, p: VffParams,
                   robot: np.ndarray | None = None) -> tuple[np.ndarray, list[list[int]]]:
    """(11.3), (11.5): n − 1 particles evenly along each passable gap between angularly consecutive
    visible obstacles (from the end ℘n of one to the start ℘1 of the next). With ``robot`` given, a
    gap whose free sweep seen from the robot is π or more gets none (its chord would run on the
    robot's other side, through the other gaps). Returns (k, 2) and the visible obstacles."""
    join = max(p.gap_min, 1e-9)
    cl = clusters(hits, join)
    out = []
    if len(cl) >= 2:
        for k in range(len(cl)):
            a, b = hits[cl[k][-1]], hits[cl[(k + 1) % len(cl)][0]]
            ell = float(np.hypot(*(b - a)))
            if ell < p.gap_min:
                continue
            if robot is not None:  # a free sweep of π or more (round the robot's back): its chord
                sweep = (math.atan2(*(b - robot)[::-1]) - math.atan2(*(a - robot)[::-1])) % (2 * math.pi)
                if sweep >= math.pi:  # would cross in front of the robot — not a gap between them
                    continue
            g = math.atan2(b[1] - a[1], b[0] - a[0])
            step = ell / p.n_particles
            for i in range(1, p.n_particles):
                out.append(a + i * step * np.array([math.cos(g), math.sin(g)]))
    return (np.asarray(out) if out else np.zeros((0, 2))), cl


def vff_step(robot: np.ndarray, hits: np.ndarray, p: VffParams, goal: np.ndarray | None = None) -> VffStep:
    """One switching step of the source/sink field (11.4)–(11.16). robot (2,) m; hits (n, 2) m."""
    robot = np.asarray(robot, float)
    ok = np.isfinite(hits[:, 0])
    pts = hits[ok]
    parts, cl = sink_particles(hits, p, robot)
    tr, ta = repulsion_terms(robot, pts), attraction_terms(robot, parts)
    Fr = np.sum(tr, axis=0) if len(pts) else np.zeros(2)
    Fa = np.sum(ta, axis=0) if len(parts) else np.zeros(2)
    Fg = np.zeros(2)
    if goal is not None and p.k_goal > 0:
        dg = np.asarray(goal, float) - robot
        n = float(np.hypot(*dg))
        if n > 1e-12:
            Fg = p.k_goal * dg / n
    F = p.psi0 * (Fr + Fa) + Fg  # (11.10); ψ of (11.16) bounds the move below
    mag = float(np.hypot(*F))
    d_min = float(np.min(np.hypot(*(pts - robot).T))) if len(pts) else math.inf
    bound = 0.5 * d_min - p.eps
    outside = bool(len(pts)) and bound < 0
    if p.psi_rule == "bound":
        length = min(mag, max(0.0, bound))
    elif mag < 0.5 * d_min:
        length = mag
    elif p.psi_rule == "half":
        length = 0.5 * d_min
    elif p.psi_rule == "literal":
        length = max(0.0, bound) * float(np.hypot(*(Fr + Fa + Fg / p.psi0)))
    else:
        length = max(0.0, bound)
    psi = p.psi0 * length / mag if mag > 0 else p.psi0  # the ψ this move amounts to (m³)
    heading = math.atan2(F[1], F[0]) if mag > 0 else 0.0
    return VffStep(heading, length, Fr, Fa, Fg, parts, d_min, psi, outside,
                   {"clusters": len(cl), "F": F.tolist(), "F_mag": mag}, tr, ta)
