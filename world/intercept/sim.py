"""The world's truth and its fixed-step integration, as a pure core (no Zenoh, no Rerun).

``WorldCore.step(commands)`` advances one tick of ``dt``: robots on S by :func:`curve_step`,
intruders by :func:`point_step`, walls of R by projection, and every crossing of S recorded as an
event with its interception verdict (Def. 3.1 / 4.1) and margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from picket.geometry import cell_condition, kth_margin, threat
from picket.scenarios.intercept import Scenario
from picket.siege import Ring, max_h
from world.kinematics import curve_step, point_step


@dataclass
class Crossing:
    """An intruder crossed S. ``time`` is interpolated inside the tick; ``margin`` = ε − distance of
    the k-th closest robot along S at that instant; intercepted iff margin >= 0."""

    intruder: int
    tick: int
    time: float
    s: float
    x: float
    y: float
    margin: float
    intercepted: bool
    within: list[int]
    k: int

    def as_event(self) -> dict[str, Any]:
        return {"type": "crossing", "intruder": self.intruder, "tick": self.tick,
                "time": round(float(self.time), 9), "s": round(float(self.s), 9), "x": round(float(self.x), 9),
                "y": round(float(self.y), 9), "margin": round(float(self.margin), 9),
                "intercepted": self.intercepted, "within_eps": self.within, "k": self.k}


@dataclass
class WorldState:
    tick: int
    c: np.ndarray  # (n,) robot arc lengths, m
    u: np.ndarray  # (n,) last applied robot commands, m/s
    xi: np.ndarray  # (m, 2) intruder positions, m
    vi: np.ndarray  # (m, 2) last applied intruder velocities, m/s
    active: np.ndarray  # (m,) intruder still in the run
    failed: np.ndarray  # (n,) robot failed (held still)


@dataclass
class WStat:
    """W over the run, from t0 on, while some intruder is active: (3.9)/(4.11) on an open S, (5.10)
    over the whole ring. climb (m): the largest net rise, max_t W(t) − min_{t' ≤ t} W(t') — unlike
    the count of rises it does not grow as dt shrinks (the bang-bang law chatters)."""

    last: float = math.nan  # the last W evaluated (NaN: none yet, or not evaluated last tick)
    w_max: float | None = None  # over the run (running, so memory stays flat over any run length)
    w_min: float | None = None
    rises: int = 0
    max_rise: float = 0.0
    first_rise_tick: int | None = None
    last_s: float = math.nan  # arg-sup of the last W (the intruder's threat point), arc length
    climb: float = 0.0


class WorldCore:
    def __init__(self, sc: Scenario):
        self.sc = sc
        self.curve = sc.build_curve()
        self.region = sc.build_region()
        r = sc.robots
        self.n = r.n
        self.m = len(sc.intruders)
        self.k = r.k
        self.eps = r.eps
        self.dt = sc.dt
        self.t0_tick = int(math.ceil(sc.sensing.t0 / sc.dt - 1e-9))
        self.state = WorldState(
            tick=0,
            c=np.asarray(r.start, float),
            u=np.zeros(self.n),
            xi=np.asarray([it.start for it in sc.intruders], float).reshape(self.m, 2),
            vi=np.zeros((self.m, 2)),
            active=np.ones(self.m, bool),
            failed=np.zeros(self.n, bool),
        )
        self.crossings: list[Crossing] = []
        self.ring = sc.ring() if sc.siege else None
        self.w = [WStat() for _ in range(self.m)]
        self.condition_t0: list[dict[str, Any]] | None = None
        self._premise_at_t0: tuple[np.ndarray, np.ndarray] | None = None
        if self.t0_tick == 0:
            self._condition_at_t0()

    # ---- queries
    @property
    def tick(self) -> int:
        return self.state.tick

    @property
    def time(self) -> float:
        return self.state.tick * self.dt

    def visible(self) -> bool:
        return self.state.tick >= self.t0_tick

    def robot_xy(self) -> np.ndarray:
        return self.curve.point(self.state.c).reshape(self.n, 2)

    def w_of(self, j: int) -> tuple[float, float]:
        """W (3.9)/(4.11) for intruder j (0-based) now, and its arg-sup s."""
        ratio = self.sc.robots.v_max / self.sc.intruders[j].v_max
        return threat(self.curve, self.state.c, self.state.xi[j], ratio, self.k, self.sc.telemetry.w_step)

    def done(self) -> bool:
        return (self.sc.runtime.stop_when_done and not self.state.active.any()) or \
            self.state.tick >= self.sc.ticks

    def _condition_at_t0(self) -> None:
        """Condition (3.7) / (4.9) at t0, per intruder: sup_P (β − α V_R/V_I) <= ε. On the siege
        ring: (5.10) over the whole ring (the closest robot of either half) per intruder, and for
        the team (5.22) max 𝓗 ≤ ε with the η of ``robots.eta`` over all intruders."""
        if self.ring is not None:
            self.condition_t0 = self._siege_condition(self.ring)
            return
        out = []
        for j in range(self.m):
            w, s = self.w_of(j)
            out.append({"intruder": j + 1, "tick": self.state.tick, "W_t0": w, "argsup_s": s,
                        "eps": self.eps, "holds": bool(w <= self.eps), "k": self.k,
                        "equation": "3.7" if self.k == 1 else "4.9"})
        if self.k == 1:  # premise (C) from the state at t0, evaluated when read (O(cell²) each)
            self._premise_at_t0 = (self.state.c.copy(), self.state.xi.copy())
        self.condition_t0 = out

    def conditions_t0(self) -> list[dict[str, Any]] | None:
        """The conditions at t0 (3.7)/(4.9)/(5.10), with the cell-guard premise (C) of every
        intruder once it is asked for. (C) is O(cell length² / step²) per robot (4 s at N = 100),
        so it is evaluated from the t0 snapshot here, after the lock-step, not inside a tick."""
        if self._premise_at_t0 is not None and self.condition_t0 is not None:
            cs, xi = self._premise_at_t0
            for j, d in enumerate(self.condition_t0):
                d.update(self._premise_c(cs, xi[j], j))
            self._premise_at_t0 = None
        return self.condition_t0

    def _premise_c(self, cs: np.ndarray, x: np.ndarray, j: int) -> dict[str, Any]:
        """The cell-guard law's premise (C) at t0 for intruder j (k = 1; picket/geometry.py:
        cell_condition) with the robots at ``cs`` and the intruder at ``x``: whether it holds
        and its worst left-hand side (m)."""
        r = self.sc.robots
        cc = cell_condition(self.curve, cs, x, r.v_max / self.sc.intruders[j].v_max, self.eps, r.v_max, self.dt)
        return {"C_holds": cc["holds"], "C_worst": cc["worst"]}

    def _siege_condition(self, ring: Ring) -> list[dict[str, Any]]:
        r = self.sc.robots
        x = self.state.xi[self.state.active]
        v_i = max(it.v_max for it in self.sc.intruders)
        d_r = r.d_r or 2.0 * ring.radius
        mh = max_h(ring, self.state.c, self.sc.m1, x, r.v_max / v_i, r.eta, d_r) if len(x) else math.nan
        out = []
        for j in range(self.m):
            w, s = self.w_of(j)
            out.append({"intruder": j + 1, "tick": self.state.tick, "W_t0": w, "argsup_s": s,
                        "eps": self.eps, "holds": bool(w <= self.eps), "k": 1, "equation": "5.10",
                        "max_H": float(mh), "max_H_holds": bool(mh <= self.eps), "eta": r.eta})
        return out

    def track_w(self) -> list[float]:
        """Evaluate W for every active intruder, count rises (the thesis's (3.11) says none)."""
        vals = []
        for j in range(self.m):
            if not self.state.active[j] or not self.visible():
                vals.append(math.nan)
                continue
            w, s_arg = self.w_of(j)
            st = self.w[j]
            st.last_s = s_arg
            if not math.isnan(st.last):
                rise = w - st.last
                if rise > 1e-9:
                    st.rises += 1
                    st.max_rise = max(st.max_rise, rise)
                    if st.first_rise_tick is None:
                        st.first_rise_tick = self.state.tick
            st.last = w
            if w == w:
                st.w_max = w if st.w_max is None else max(st.w_max, w)
                st.w_min = w if st.w_min is None else min(st.w_min, w)
                st.climb = max(st.climb, w - st.w_min)
            vals.append(w)
        return vals

    def _exit_through_s(self, x0: np.ndarray, x1: np.ndarray) -> tuple[float, float] | None:
        """(τ, s) when the motion x0 -> x1 leaves R through S, else None. The exit point of the
        convex region is computed first, so a run at an end point of S (a corner) is caught."""
        if np.allclose(x0, x1):
            return None
        hit = self.curve.crossing(x0, x1)
        if hit is not None:
            return hit
        tau = self.region.exit_param(x0, x1)
        if tau is None:
            return None
        p = x0 + tau * (x1 - x0)
        s = self.curve.project(p)
        if float(np.hypot(*(self.curve.point(s) - p))) < 1e-7:
            return (tau, s)
        return None

    # ---- integration
    def step(self, u: np.ndarray, compliant: np.ndarray, vi: np.ndarray) -> list[Crossing]:
        """Advance one tick. u (n,) m/s, compliant (n,) bool, vi (m, 2) m/s. Returns new crossings."""
        st = self.state
        dt = self.dt
        c0 = st.c.copy()
        u = np.where(np.isfinite(u), u, 0.0)
        if self.ring is None:
            c1 = curve_step(c0, u, dt, self.sc.robots.v_max, self.curve.length, compliant, st.failed)
        else:  # the siege ring: each group on its half, order kept, never past P1 / P2 (Ch. 5-6)
            m1, L = self.sc.m1, self.ring.L
            c1 = np.concatenate([
                curve_step(c0[:m1], u[:m1], dt, self.sc.robots.v_max, L, compliant[:m1], st.failed[:m1]),
                L + curve_step(c0[m1:] - L, u[m1:], dt, self.sc.robots.v_max, L, compliant[m1:], st.failed[m1:])])
        new: list[Crossing] = []
        xi1 = st.xi.copy()
        for j in range(self.m):
            if not st.active[j]:
                continue
            x0 = st.xi[j]
            x1 = point_step(x0, vi[j], dt, self.sc.intruders[j].v_max)
            hit = self._exit_through_s(x0, x1)
            if hit is not None:
                tau, s = hit
                c_at = c0 + tau * (c1 - c0)
                margin, within = kth_margin(c_at, s, self.k, self.eps, self.curve.length, self.curve.closed)
                p = x0 + tau * (x1 - x0)
                cr = Crossing(j + 1, st.tick + 1, (st.tick + tau) * dt, s, float(p[0]), float(p[1]),
                              margin, margin >= 0, within, self.k)
                new.append(cr)
                st.active[j] = False
                xi1[j] = p
            else:
                xi1[j] = self.region.project_inside(x1)
            st.vi[j] = (xi1[j] - x0) / dt
        st.u = (c1 - c0) / dt
        st.c = c1
        st.xi = xi1
        st.tick += 1
        self.crossings.extend(new)
        if self.condition_t0 is None and st.tick >= self.t0_tick:
            self._condition_at_t0()
        return new
