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
- the resultant F = ψ(F_r + F_a) (11.10), plus, as our documented extension, a goal attraction
  k_goal·(goal − robot)/|goal − robot| (k_goal = 0 reproduces the thesis);
- the move (11.11): heading θ̂ = the angle of F, and a displacement |F| (m) over the next sojourn
  interval, bounded by (11.12)/(11.16) with d = inf d_i^j, the nearest visible point. Three readings:
  ``psi_rule = "half"`` (default): min(|F|, d/2) — the switch of (11.16) as the bound; the
  thesis's own run (closest 7.17 dm with ε = 5 dm, d/2 − ε < 0) can only be this one;
  ``psi_rule = "step"``: |F| if |F| < d/2, else max(0, d/2 − ε) — the proof's "at most half the
  distance to the nearest point, less ε" (the robot stops when nearer than 2ε);
  ``psi_rule = "literal"``: ψ = 1 if |F| < d/2, else ψ = max(0, inf(d/2 − ε)) multiplying the
  resultant, as (11.16) is written.
  When inf(d/2 − ε) < 0 (nearer than 2ε) no ψ ≥ 0 meets (11.12): the scan is flagged
  ``outside_11_12`` (Theorem 11.1 says nothing then). The robot's speed limit caps the
  displacement at v·T in every reading (at the thesis's T = 0.01 s it is what binds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.laws.nav import clusters

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class VffParams:
    """eps (m) ε; r (m) the robot's circumradius (11.3); n_particles n of (11.5); k_goal the goal
    term's weight (m per sojourn interval); psi_rule: "step" | "literal"."""

    eps: float
    r: float
    n_particles: int = 10
    k_goal: float = 0.0
    psi_rule: str = "half"

    @property
    def gap_min(self) -> float:
        """(11.3): obstacles closer than 2√3·r are one obstacle."""
        return 2.0 * SQRT3 * self.r


@dataclass
class VffStep:
    """heading (rad), length (m, the displacement over the next interval), the force parts (2,)
    each, the sink particles (k, 2), d_min (m), psi, and whether (11.12) could be met."""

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


def repulsion(robot: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(11.4)/(11.7) with ψ = 1: Σ (robot − p)/|robot − p|³ over the visible points (k, 2)."""
    if len(pts) == 0:
        return np.zeros(2)
    d = robot - pts
    r = np.hypot(d[:, 0], d[:, 1])
    r = np.maximum(r, 1e-9)
    return np.sum(d / r[:, None] ** 3, axis=0)


def attraction(robot: np.ndarray, particles: np.ndarray) -> np.ndarray:
    """(11.6)/(11.8) with ψ = 1: Σ (p − robot)/|p − robot|³ over the sink particles (k, 2)."""
    if len(particles) == 0:
        return np.zeros(2)
    d = particles - robot
    r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    return np.sum(d / r[:, None] ** 3, axis=0)


def sink_particles(hits: np.ndarray, p: VffParams, robot: np.ndarray | None = None) -> tuple[np.ndarray, list[list[int]]]:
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
    Fr = repulsion(robot, pts)
    Fa = attraction(robot, parts)
    Fg = np.zeros(2)
    if goal is not None and p.k_goal > 0:
        dg = np.asarray(goal, float) - robot
        n = float(np.hypot(*dg))
        if n > 1e-12:
            Fg = p.k_goal * dg / n
    F = Fr + Fa + Fg  # (11.10) with ψ factored: ψ bounds the move below
    mag = float(np.hypot(*F))
    d_min = float(np.min(np.hypot(*(pts - robot).T))) if len(pts) else math.inf
    bound = 0.5 * d_min - p.eps
    outside = bool(len(pts)) and bound < 0
    if mag < 0.5 * d_min:
        psi, length = 1.0, mag
    elif p.psi_rule == "half":
        psi, length = 0.5 * d_min / mag, 0.5 * d_min
    elif p.psi_rule == "literal":
        psi = max(0.0, bound)
        length = psi * mag
    else:
        psi = max(0.0, bound) / mag if mag > 0 else 0.0
        length = max(0.0, bound)
    heading = math.atan2(F[1], F[0]) if mag > 0 else 0.0
    return VffStep(heading, length, Fr, Fa, Fg, parts, d_min, psi, outside,
                   {"clusters": len(cl), "F": F.tolist(), "F_mag": mag})
