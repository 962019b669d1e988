"""Switching navigation among static obstacles (thesis Ch. 8–10): pure control laws, no Zenoh, no Rerun.

At a switching point a robot has one range scan: the ray hits ``hits`` (n_rays, 2) in metres, NaN
where a ray saw nothing, ray k at angle ``angle0 + 2πk/n``. It plans one straight segment
(:class:`Step`), drives it blind, and scans again at its end. The readings of the thesis's vague
constructions are in docs/nav.md; in short:

- *visible obstacles* are runs of consecutive rays whose hit points are closer than the passable
  gap width (:func:`clusters`) — a robot cannot tell two obstacles apart through a gap it could not
  pass anyway;
- PESA (Ch. 8, :func:`pesa_step`): p1 and p2 are the two extreme visible points of the obstacle
  (8.2: ℓ1, ℓ2 are the sups over the rays either side), p1 the one on the travel side, and θd is
  turned off the line ℓ1 (robot → p1) away from the obstacle, as Prop. 8.1 says
  (``pesa_points = "extreme"``, the default); ``"nearest"`` keeps the earlier reading: p1 the
  visible point nearest the robot, p2 the travel-side extreme, θd off the chord p1 → p2; the chord
  L1 = |p1 p2| (8.3), L2 ⊥ L1 of length ε at the midpoint (8.4), L4 through p1 and L2's end meets
  L3 ⊥ L1 at p2 at height 2ε, so θd = atan(2ε / L1) (8.5); the robot moves L1/2 (Prop. 8.1,
  eq. 8.13 for k = 1);
- modified PESA (Ch. 9, :func:`mpesa_step`): passable gaps (9.10), the widest (9.11), heading
  (9.15) as the resultant of L1j'·(cos α1, sin α1) and L1j''·(cos(δ − α2), sin(δ − α2)) in the
  frame of ℓ1^{j'}, α_j = atan(2ε / L1j) (9.8)–(9.9), length min(L1j', L1j'')/2 (9.13); (9.12)
  is reported as written (``L_9_12``, with cos(α1 + α2)) beside half the length of the resultant
  whose direction is (9.15) (``L_resultant``): they differ, and neither is the step length;
- decentralised trapping (Ch. 10, :func:`trap_step`): the same gap, heading (10.13) and length
  (10.12) with α_j = atan(4ε / L1j) (L2 = 2ε in 10.8). I_{1j''} is not defined in the thesis;
  ``trap_I = "length"`` (default) reads it as the length l_{1j''} = √((L1j''/4)² + ε²) of the
  j''-leg, the mirror of the j'-leg (L1j'/4, ε) that (10.18) adds it to — the proof moves the robot
  to O4 "with the length l_{1j''}" and (10.17) resolves I_{1j''} along α3; ``"quarter"`` is the
  earlier I = L1j''/4;
- ``goal`` and ``free`` rules (ours: the thesis does not say how the team makes progress): go
  straight towards the goal when the segment of length min(|goal|, R − ε) clears every visible
  obstacle by ε;
- the safety extension (:func:`make_safe`, option ``safety = "clearance"``, off by default): the
  thesis's segment is checked against the hit polylines and, if it passes closer than ε + margin,
  the nearest safe heading / the longest safe length is taken instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

TAU = 2.0 * math.pi
#: a Step's rules: ours (goal, free: straight at the goal; hold: no step), the thesis's (pesa, mpesa, trap)
RULES = ("goal", "free", "pesa", "mpesa", "trap", "hold")
THESIS_RULES = ("pesa", "mpesa", "trap")
#: readings of (8.2): the two extreme visible points, or the nearest point and the travel-side extreme
PESA_POINTS = ("extreme", "nearest")
#: readings of I_{1j''} (10.12)-(10.13): the j''-leg's length √((L1j''/4)² + ε²), or L1j''/4
TRAP_I = ("length", "quarter")


@dataclass(frozen=True)
class NavParams:
    """eps (m): the minimum allowed distance ε; R (m) the sensor radius; r_body (m) the robot's
    radius (0: pointwise, as in the thesis); gap_factor κ: a gap d is passable when
    d >= κ·2(r_body + ε) (our reading of d / 2r ≫ 1 + ε, 9.10); margin (m): the safety
    extension's extra clearance; step_min (m): the shortest step the safety extension accepts."""

    eps: float
    R: float
    r_body: float = 0.0
    gap_factor: float = 1.0
    margin: float = 0.0
    step_min: float = 0.05
    alpha_height: float = 2.0  # L3 / ε: 2 in Ch. 8-9 (L2 = ε), 4 in Ch. 10 (L2 = 2ε)
    pesa_points: str = "extreme"  # one of PESA_POINTS: how (8.2) picks p1, p2
    trap_I: str = "length"  # one of TRAP_I: the reading of I_{1j''} in (10.12)-(10.13)

    @property
    def join(self) -> float:
        """Hit points closer than this are one visible obstacle (the passable gap width)."""
        return self.gap_factor * 2.0 * (self.r_body + self.eps)


@dataclass
class Step:
    """One planned segment: ``rule`` (one of RULES), heading (rad,
    world frame), length (m), target (x, y) m; ``info``: the construction's internals (for Rerun
    and the tests); ``adjusted``: the safety extension changed it."""

    rule: str
    heading: float
    length: float
    target: tuple[float, float]
    info: dict[str, Any] = field(default_factory=dict)
    adjusted: bool = False


def _unit(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _ang(v: np.ndarray) -> float:
    return math.atan2(float(v[1]), float(v[0]))


def wrap(a: float) -> float:
    """Angle to (−π, π]."""
    a = math.fmod(a + math.pi, TAU)
    if a <= 0:
        a += TAU
    return a - math.pi


# ---------------------------------------------------------------- what the scan shows
def clusters(hits: np.ndarray, join: float) -> list[list[int]]:
    """Visible obstacles: maximal runs of consecutive rays (cyclically) with hits, neighbours'
    points closer than ``join`` (m). Each is a list of ray indices in counter-clockwise order."""
    n = len(hits)
    ok = np.isfinite(hits[:, 0])
    if not ok.any():
        return []
    linked = np.zeros(n, bool)  # linked[k]: ray k and k+1 are one obstacle
    for k in range(n):
        k2 = (k + 1) % n
        if ok[k] and ok[k2]:
            linked[k] = float(np.hypot(*(hits[k] - hits[k2]))) <= join
    if ok.all() and linked.all():
        return [list(range(n))]
    # start after a break
    start = next(k for k in range(n) if not (ok[(k - 1) % n] and linked[(k - 1) % n]) and ok[k])
    out: list[list[int]] = []
    cur: list[int] = []
    for s in range(n):
        k = (start + s) % n
        if not ok[k]:
            if cur:
                out.append(cur)
                cur = []
            continue
        cur.append(k)
        if not linked[k]:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def polylines(hits: np.ndarray, cl: list[list[int]]) -> list[np.ndarray]:
    """Each visible obstacle as the polyline through its hit points (m, 2)."""
    return [hits[c] for c in cl]


def seg_point_dist(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance from the segment a–b to each point of p (k, 2)."""
    ab = b - a
    L2 = float(ab @ ab)
    if L2 == 0.0:
        return np.hypot(*(p - a).T)
    t = np.clip((p - a) @ ab / L2, 0.0, 1.0)
    return np.hypot(*(p - (a + t[:, None] * ab)).T)


def seg_seg_dist(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
    """Distance between segments a–b and c–d (m)."""
    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
        return float((p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]))

    d1, d2 = cross(a, b, c), cross(a, b, d)
    d3, d4 = cross(c, d, a), cross(c, d, b)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0
    return float(min(seg_point_dist(a, b, np.array([c, d])).min(), seg_point_dist(c, d, np.array([a, b])).min()))


def segment_clearance(a: np.ndarray, b: np.ndarray, lines: list[np.ndarray]) -> float:
    """The smallest distance from the segment a–b to the visible obstacles (their hit polylines)."""
    best = math.inf
    for pl in lines:
        best = min(best, float(seg_point_dist(a, b, pl).min()))
        for k in range(len(pl) - 1):
            best = min(best, seg_seg_dist(a, b, pl[k], pl[k + 1]))
    return best


# ---------------------------------------------------------------- Ch. 8
def pesa_step(robot: np.ndarray, p1: np.ndarray, p2: np.ndarray, eps: float, height: float = 2.0,
              side: int = 0) -> Step:
    """PESA (Ch. 8, eqs. 8.3–8.5, Prop. 8.1, 8.13 for the leader): chord L1 = |p1 p2| (8.3), θd =
    atan(L3 / L1) with L3 = height·ε (8.4–8.5: L2 = ε at the midpoint, L4 from p1 through L2's end),
    move L1/2 at θd. The frame of θd: with ``side`` = ±1 (the extreme-points reading of 8.2, p1 the
    travel-side extreme) Prop. 8.1's "based on the line ℓ1", robot → p1, turned by side·θd away
    from the obstacle; with side = 0 (the nearest-point reading) the chord direction p1 → p2,
    tilted to the robot's side of the chord. robot, p1, p2: (2,) m. Returns the step (``info``: L1,
    theta_d, p3 the midpoint, p4 L2's end)."""
    robot, p1, p2 = (np.asarray(x, float) for x in (robot, p1, p2))
    L1 = float(np.hypot(*(p2 - p1)))
    if L1 < 1e-12:  # no chord (the robot is on the obstacle): no PESA step
        return Step("hold", 0.0, 0.0, (float(robot[0]), float(robot[1])), {"L1": L1})
    u = (p2 - p1) / L1
    n = np.array([-u[1], u[0]])
    if float((robot - p1) @ n) < 0:
        n = -n
    theta_d = math.atan2(height * eps, L1)
    if side:
        heading = wrap(_ang(p1 - robot) + side * theta_d)
    else:
        heading = _ang(math.cos(theta_d) * u + math.sin(theta_d) * n)
    length = 0.5 * L1
    tgt = robot + length * _unit(heading)
    p3 = 0.5 * (p1 + p2)
    return Step("pesa", heading, length, (float(tgt[0]), float(tgt[1])),
                {"L1": L1, "theta_d": theta_d, "p1": p1.tolist(), "p2": p2.tolist(), "p3": p3.tolist(),
                 "p4": (p3 + eps * n).tolist(), "frame": "l1" if side else "chord"})


def pesa_points(robot: np.ndarray, pts: np.ndarray, side: int,
                reading: str = "extreme") -> tuple[np.ndarray, np.ndarray]:
    """p1, p2 of (8.2) on one visible obstacle ``pts`` (k, 2) m, rays counter-clockwise; the
    travel-side extreme is the last ray for side = +1, the first for −1.
    ``reading = "extreme"``: ℓ1, ℓ2 of (8.2) are the sups of the distance over the rays either
    side, so p1, p2 are the two ends of the visible run — p1 the travel-side one (Prop. 8.1 turns
    off the line ℓ1 to it), p2 the other. ``"nearest"``: p1 the visible point nearest the robot,
    p2 the travel-side extreme (if that is p1, the other end)."""
    fwd = pts[-1] if side > 0 else pts[0]
    back = pts[0] if side > 0 else pts[-1]
    if reading == "extreme":
        return fwd, back
    d = np.hypot(*(pts - robot).T)
    p1 = pts[int(np.argmin(d))]
    p2 = back if float(np.hypot(*(fwd - p1))) < 1e-9 else fwd
    return p1, p2


def choose_side(robot: np.ndarray, pts: np.ndarray, goal: np.ndarray) -> int:
    """Go round the obstacle by the end nearer (in angle, seen from the robot) to the goal direction;
    +1: counter-clockwise end (the last ray), −1: the first. Ties: +1."""
    g = _ang(goal - robot)
    e_ccw = abs(wrap(_ang(pts[-1] - robot) - g))
    e_cw = abs(wrap(_ang(pts[0] - robot) - g))
    return -1 if e_cw < e_ccw else +1


# ---------------------------------------------------------------- Ch. 9 and 10: gaps
@dataclass(frozen=True)
class Gap:
    """The free space between visible obstacles A (its last ray, counter-clockwise) and B (its first
    ray). near/far: which of the two is j' (gap end nearer the robot, Prop. 9.1) and j''.
    width (m): |end_A − start_B|; bearing (rad): the middle of the free sweep, counter-clockwise from
    A's end to B's start, seen from the robot."""

    a: int
    b: int
    width: float
    bearing: float
    end_a: tuple[float, float]
    start_b: tuple[float, float]


def gaps(robot: np.ndarray, hits: np.ndarray, cl: list[list[int]]) -> list[Gap]:
    """Gaps between angularly consecutive visible obstacles (counter-clockwise, cyclically; none with
    fewer than two obstacles). The set 𝔇 of Definition 10.1 / Assumption 9.1."""
    out: list[Gap] = []
    m = len(cl)
    if m < 2:
        return out
    for k in range(m):
        A, B = cl[k], cl[(k + 1) % m]
        ea, sb = hits[A[-1]], hits[B[0]]
        a0 = _ang(ea - robot)
        sweep = (_ang(sb - robot) - a0) % TAU  # the gap runs counter-clockwise from A's end to B's start
        out.append(Gap(k, (k + 1) % m, float(np.hypot(*(ea - sb))), wrap(a0 + 0.5 * sweep),
                       (float(ea[0]), float(ea[1])), (float(sb[0]), float(sb[1]))))
    return out


def passable(g: Gap, p: NavParams) -> bool:
    """(9.10)/(10.10), our reading: the gap fits the robot with ε on both sides, times κ."""
    return g.width >= p.gap_factor * 2.0 * (p.r_body + p.eps)


def widest_gap(robot: np.ndarray, goal: np.ndarray, gs: list[Gap], p: NavParams) -> Gap | None:
    """(9.11)/(10.11)/(10.20): the widest passable gap among those ahead (bearing within 90° of the
    goal direction). None if there is none."""
    g_dir = _ang(goal - robot)
    cand = [g for g in gs if passable(g, p) and abs(wrap(g.bearing - g_dir)) <= 0.5 * math.pi]
    if not cand:
        return None
    return max(cand, key=lambda g: (g.width, -abs(wrap(g.bearing - g_dir))))


def _gap_frame(robot: np.ndarray, g: Gap, hits: np.ndarray, cl: list[list[int]]) -> dict[str, Any]:
    """The construction of Fig. 9.1/10.1 for gap g: j' is the obstacle whose gap end is nearer the
    robot; ℘1 its gap end, ℘2 its far end, L1j = |℘1 ℘2| (9.7/10.7); the frame's x-axis is ℓ1^{j'}
    (robot → ℘1^{j'}), σ = +1 when j'' lies counter-clockwise of it; δ = |∠ ℘1^{j'} robot ℘1^{j''}|."""
    A, B = cl[g.a], cl[g.b]
    ea, sb = np.array(g.end_a), np.array(g.start_b)
    fa, fb = hits[A[0]], hits[B[-1]]  # far ends
    if float(np.hypot(*(ea - robot))) <= float(np.hypot(*(sb - robot))):
        n1, f1, n2, f2 = ea, fa, sb, fb
    else:
        n1, f1, n2, f2 = sb, fb, ea, fa
    x_axis = _ang(n1 - robot)
    dd = wrap(_ang(n2 - robot) - x_axis)
    return {"x_axis": x_axis, "sigma": 1.0 if dd >= 0 else -1.0, "delta": abs(dd),
            "L1a": float(np.hypot(*(n1 - f1))), "L1b": float(np.hypot(*(n2 - f2))),
            "near": n1.tolist(), "far": n2.tolist()}


def mpesa_step(robot: np.ndarray, g: Gap, hits: np.ndarray, cl: list[list[int]], p: NavParams) -> Step:
    """Modified PESA (Ch. 9): α_j = atan(2ε / L1j) (9.9), heading β (9.15) and the step
    ℓ̃ = min(L1j', L1j'') / 2 (9.13). Reported, not used: L̃ of (9.12) as written,
    ½√(L1j'² + L1j''² + 2 L1j' L1j'' cos(α1 + α2)) (``L_9_12``), and half the length of the
    resultant whose direction (9.15) takes, ½|L1j'·e(α1) + L1j''·e(δ − α2)| (``L_resultant``).
    robot (2,) m."""
    f = _gap_frame(robot, g, hits, cl)
    La, Lb, delta = max(f["L1a"], 1e-9), max(f["L1b"], 1e-9), f["delta"]
    a1 = math.atan2(p.alpha_height * p.eps, La)
    a2 = math.atan2(p.alpha_height * p.eps, Lb)
    ax, ay = La * math.cos(a1) + Lb * math.cos(delta - a2), La * math.sin(a1) + Lb * math.sin(delta - a2)
    beta = math.atan2(ay, ax)
    L_9_12 = 0.5 * math.sqrt(La * La + Lb * Lb + 2 * La * Lb * math.cos(a1 + a2))
    L_res = 0.5 * math.hypot(ax, ay)
    length = 0.5 * min(La, Lb)
    heading = wrap(f["x_axis"] + f["sigma"] * beta)
    tgt = robot + length * _unit(heading)
    return Step("mpesa", heading, length, (float(tgt[0]), float(tgt[1])),
                {**f, "alpha1": a1, "alpha2": a2, "beta": beta, "L_9_12": L_9_12, "L_resultant": L_res,
                 "gap_width": g.width})


def trap_step(robot: np.ndarray, g: Gap, hits: np.ndarray, cl: list[list[int]], p: NavParams) -> Step:
    """Decentralised trapping (Ch. 10): α3 = δ − α2 (10.15), I per ``p.trap_I`` (module docstring), heading
    β = atan((ε + I sin α3) / (L1j'/4 + I cos α3)) (10.13) and length
    L̃ = √((L1j'/4 + I cos α3)² + (ε + I sin α3)²) (10.12), in the frame of ℓ1^{j'}."""
    f = _gap_frame(robot, g, hits, cl)
    La, Lb, delta = max(f["L1a"], 1e-9), max(f["L1b"], 1e-9), f["delta"]
    a2 = math.atan2(p.alpha_height * p.eps, Lb)
    a3 = delta - a2
    i_len = math.hypot(0.25 * Lb, p.eps) if p.trap_I == "length" else 0.25 * Lb  # I of (10.12)-(10.15)
    x, y = 0.25 * La + i_len * math.cos(a3), p.eps + i_len * math.sin(a3)
    beta = math.atan2(y, x)
    length = math.hypot(x, y)
    heading = wrap(f["x_axis"] + f["sigma"] * beta)
    tgt = robot + length * _unit(heading)
    return Step("trap", heading, length, (float(tgt[0]), float(tgt[1])),
                {**f, "alpha2": a2, "alpha3": a3, "I": i_len, "beta": beta, "gap_width": g.width})


# ---------------------------------------------------------------- the switching-point planner
def free_step(robot: np.ndarray, goal: np.ndarray, lines: list[np.ndarray], p: NavParams) -> Step | None:
    """Goal / free rule (ours): straight at the goal for min(|goal − robot|, R − ε) when that segment
    clears every visible obstacle by ε (+ r_body). None when it does not."""
    d = goal - robot
    dist = float(np.hypot(*d))
    if dist < 1e-12:
        return Step("goal", 0.0, 0.0, (float(goal[0]), float(goal[1])))
    L = min(dist, max(0.0, p.R - p.eps - p.r_body))
    h = d / dist
    tgt = robot + L * h
    if segment_clearance(robot, tgt, lines) < p.eps + p.r_body:
        return None
    return Step("goal" if L >= dist - 1e-12 else "free", _ang(h), L, (float(tgt[0]), float(tgt[1])))


def blocking(robot: np.ndarray, goal: np.ndarray, lines: list[np.ndarray], p: NavParams) -> int:
    """The visible obstacle that blocks the way to the goal: the nearest one to the straight
    segment of length min(|goal|, R) (index into ``lines``)."""
    d = goal - robot
    dist = float(np.hypot(*d))
    tgt = robot + min(dist, p.R) * d / max(dist, 1e-12)
    return int(np.argmin([segment_clearance(robot, tgt, [pl]) for pl in lines]))


def plan(law: str, robot: np.ndarray, goal: np.ndarray, hits: np.ndarray, p: NavParams,
         side: int = 0) -> tuple[Step, int]:
    """One switching step of ``law`` (pesa | mpesa | trap) from one scan. Returns the step and the
    side (±1) the robot goes round an obstacle by (kept between steps so it does not dither; 0
    once it heads for the goal again). robot, goal (2,) m; hits (n_rays, 2) m, NaN = no hit."""
    robot, goal = np.asarray(robot, float), np.asarray(goal, float)
    cl = clusters(hits, p.join)
    lines = polylines(hits, cl)
    st = free_step(robot, goal, lines, p)
    if st is not None:
        st.info["clusters"] = len(cl)
        return st, 0
    if law in ("mpesa", "trap"):
        g = widest_gap(robot, goal, gaps(robot, hits, cl), p)
        if g is not None:
            st = (mpesa_step if law == "mpesa" else trap_step)(robot, g, hits, cl, p)
            st.info["clusters"] = len(cl)
            return st, 0
    b = blocking(robot, goal, lines, p)
    pts = lines[b]
    s = side or choose_side(robot, pts, goal)
    p1, p2 = pesa_points(robot, pts, s, p.pesa_points)
    if float(np.hypot(*(p2 - p1))) < 1e-9:  # one visible point: the chord is the ray spacing, across the ray
        r1 = p1 - robot
        p2 = p1 + s * np.array([-r1[1], r1[0]]) * (TAU / len(hits))
    st = pesa_step(robot, p1, p2, p.eps, p.alpha_height, s if p.pesa_points == "extreme" else 0)
    st.info.update(clusters=len(cl), side=s)
    return st, s


def make_safe(st: Step, robot: np.ndarray, hits: np.ndarray, p: NavParams, n_headings: int = 36) -> Step:
    """The safety extension (ours, ``safety = "clearance"``): keep the thesis's step if its segment
    clears every visible obstacle (hit polylines) by ε + margin + r_body and stays within R − ε of
    the scan; else the heading nearest the thesis's one (in 10° steps either way) with the longest
    safe length (halving down to step_min). A step of length 0 (rule ``hold``) if none is safe."""
    robot = np.asarray(robot, float)
    lines = polylines(hits, clusters(hits, p.join))
    need = p.eps + p.margin + p.r_body
    L_cap = max(0.0, p.R - p.eps - p.r_body)

    def ok(h: float, L: float) -> bool:
        return L <= L_cap + 1e-12 and segment_clearance(robot, robot + L * _unit(h), lines) >= need

    L0 = min(st.length, L_cap)
    if st.length <= L_cap + 1e-12 and ok(st.heading, st.length):
        return st
    for k in range(n_headings):
        for sgn in ((1,) if k == 0 else (1, -1)):
            h = wrap(st.heading + sgn * k * TAU / n_headings)
            L = L0
            while L >= p.step_min:
                if ok(h, L):
                    tgt = robot + L * _unit(h)
                    return Step(st.rule, h, L, (float(tgt[0]), float(tgt[1])),
                                {**st.info, "thesis_heading": st.heading, "thesis_length": st.length}, True)
                L *= 0.5
    return Step("hold", st.heading, 0.0, (float(robot[0]), float(robot[1])),
                {**st.info, "thesis_heading": st.heading, "thesis_length": st.length}, True)


# ---------------------------------------------------------------- unicycle tracking and followers
def turn_then_drive(pose: tuple[float, float, float], target: tuple[float, float], v_max: float,
                    w_max: float, dt: float, tol: float = 1e-6) -> tuple[float, float]:
    """Unicycle command (v m/s, ω rad/s) that keeps the path on the straight segment to ``target``:
    turn in place (|ω| <= w_max) until the heading error is below ``tol`` rad (or the turn completes
    within this tick), then drive at min(v_max, dist/dt) with the residual correction."""
    x, y, th = pose
    dx, dy = target[0] - x, target[1] - y
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return 0.0, 0.0
    err = wrap(math.atan2(dy, dx) - th)
    w = max(-w_max, min(w_max, err / dt))
    if abs(err) > tol:
        return 0.0, w  # turn in place (this tick completes the turn when |err| <= w_max·dt)
    return min(v_max, dist / dt), w


def follower_target(path: dict[int, tuple[float, float]], reached: int, pred_reached: int) -> int | None:
    """(8.12)–(8.13)/(9.17)–(9.18), our chain reading: a follower heads for the next switching
    position of the path its predecessor laid (the leader's switching positions, index order),
    and only once the predecessor has moved on past it (pred_reached > next), so it never travels
    further than its predecessor's last displacement. Returns the path index to head for, or None."""
    nxt = reached + 1
    if nxt in path and pred_reached > nxt:
        return nxt
    return None
