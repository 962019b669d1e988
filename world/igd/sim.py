"""The IGD world (thesis Ch. 7): robots moving cell to cell in the corridor, intruders that cross
it or hide in it, continuous detection within R, and the scan record (monitoring periods).

Pure: no Zenoh, no Rerun. Robots take planar velocity commands (|v| <= V, eq. 7.5); intruders
appear at the entry they choose (INTRUDER_ENTRY) and then take velocity commands (|v| <= v_I).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from picket.corridor import Corridor, first_contact, scanned_cell
from picket.scenarios.igd import IgdScenario
from world.kinematics import clip_speed


@dataclass
class IntruderState:
    status: str = "waiting"  # waiting | active | detected | escaped | missed
    xy: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    appeared: float | None = None
    detected_at: float | None = None
    detected_by: int | None = None
    entry: tuple[float, float] | None = None


def co_located(c: Corridor, xy: np.ndarray, failed: np.ndarray) -> bool:
    """Whether two or more live robots (positions (n, 2) m, ``failed`` (n,)) are on one cell. A
    killed robot is not counted: the team treats it as absent (Alg. 7.2) and scans its cell."""
    cells = [c.cell_of(p) for p, f in zip(xy, failed) if not f]
    return len(set(cells)) < len(cells)


class IgdWorldCore:
    def __init__(self, sc: IgdScenario):
        self.sc = sc
        self.c: Corridor = sc.corridor.build()
        self.n = sc.n_robots
        self.m = len(sc.intruders)
        self.dt = sc.dt
        self.tick = 0
        self.xy = np.asarray([self.c.centre(s) for s in sc.robots.start], float).reshape(self.n, 2)
        self.failed = np.zeros(self.n, bool)
        self.intr = [IntruderState() for _ in range(self.m)]
        self.last_scan = np.full(self.c.n_cells, -math.inf)
        self.last_by = np.zeros(self.c.n_cells, int)  # robot (1-based) of each cell's last scan, 0: never
        self.cell_scans = np.zeros(self.c.n_cells, int)  # scans per cell
        self.scanned: set[int] = set()
        self.period_start = 0.0
        self.periods: list[dict[str, float]] = []
        self.scans = 0
        self.tol = 0.5 * sc.robots.v * sc.dt + 1e-9
        #: how long a hider must stay undetected to be missed (s; default one sweep period, the
        #: same for both methods)
        self.deadline = [sc.deadline(j) for j in range(self.m)]
        self._events: list[dict[str, Any]] = []
        #: decision epochs ended, and those that ended with two or more live robots on one cell
        self.epochs_ended = 0
        self.co_locations = 0
        self._scan(0.0)

    @property
    def time(self) -> float:
        return self.tick * self.dt

    def _scan(self, t: float) -> None:
        """Scan tracking: a robot at a cell's centre scans it (which cell, when, by whom); a
        monitoring period ends when every cell has been scanned since the last one ended."""
        for i in range(self.n):
            if self.failed[i]:
                continue
            cell = scanned_cell(self.c, self.xy[i], self.tol)
            if cell is None or self.last_scan[cell] == t:
                continue
            fresh = self.last_by[cell] == 0 or t - self.last_scan[cell] > self.dt * 1.5
            self.last_scan[cell] = t
            self.last_by[cell] = i + 1
            if fresh:  # a robot staying on a cell keeps it scanned; count the visit once
                self.scans += 1
                self.cell_scans[cell] += 1
                self._events.append({"type": "scan", "tick": self.tick, "cell": int(cell), "robot": i + 1,
                                     "period": len(self.periods)})
            self.scanned.add(cell)
        if len(self.scanned) == self.c.n_cells:
            d = t - self.period_start
            self.periods.append({"end": t, "duration": d, "epochs": d / self.sc.epoch})
            self._events.append({"type": "period_end", "tick": self.tick, "period": len(self.periods) - 1,
                                 "duration": round(d, 9), "epochs": round(d / self.sc.epoch, 9)})
            self.scanned = set()
            self.period_start = t

    def place(self, j: int, xy: tuple[float, float]) -> bool:
        """An intruder appears at its chosen entry (clamped onto ∂L1 for a crosser, into the corridor
        for a hider). Only once, and not before its appearance time."""
        st = self.intr[j]
        spec = self.sc.intruders[j]
        if st.status != "waiting" or self.time + 1e-9 < spec.appear:
            return False
        x = float(np.clip(xy[0], 0.0, self.c.width))
        y = 0.0 if spec.kind == "crosser" else float(np.clip(xy[1], 0.0, self.c.height))
        st.xy = np.asarray([x, y])
        st.status, st.appeared, st.entry = "active", self.time, (x, y)
        self._detect(j, st.xy, st.xy, self.xy, self.xy)
        return True

    def _detect(self, j: int, p0: np.ndarray, p1: np.ndarray, r0: np.ndarray, r1: np.ndarray) -> None:
        st = self.intr[j]
        best: tuple[float, int] | None = None
        for i in range(self.n):
            if self.failed[i]:
                continue
            tau = first_contact(p0, p1, r0[i], r1[i], self.c.R)
            if tau is not None and (best is None or tau < best[0]):
                best = (tau, i)
        if best is not None:
            st.status = "detected"
            st.detected_at = (self.tick + best[0]) * self.dt if p0 is not p1 else self.time
            st.detected_by = best[1] + 1
            st.xy = p0 + best[0] * (p1 - p0)

    def step(self, rv: np.ndarray, iv: np.ndarray) -> list[dict[str, Any]]:
        """Advance dt: robots by their velocities (n, 2), intruders (m, 2). Returns events."""
        r0 = self.xy.copy()
        r1 = self.robots_next(rv)
        events = self.intruders_step(iv, r0, r1)
        self.xy = r1
        self.tick += 1
        self._scan(self.time)
        if self.tick % self.sc.epoch_ticks == 0:
            self.epochs_ended += 1
            self.co_locations += co_located(self.c, self.xy, self.failed)
        events += self._events
        self._events = []
        return events

    def robots_next(self, rv: np.ndarray) -> np.ndarray:
        """The robots' positions (n, 2) m after dt at velocities ``rv`` (|v| <= V, eq. 7.5), in the corridor."""
        r0 = self.xy
        r1 = r0.copy()
        for i in range(self.n):
            if not self.failed[i]:
                r1[i] = r0[i] + clip_speed(rv[i], self.sc.robots.v * (1 + 1e-9)) * self.dt
        r1[:, 0] = np.clip(r1[:, 0], 0.0, self.c.width)
        r1[:, 1] = np.clip(r1[:, 1], 0.0, self.c.height)
        return r1

    def intruders_step(self, iv: np.ndarray, r0: np.ndarray, r1: np.ndarray) -> list[dict[str, Any]]:
        """The intruders' move over this tick (velocities ``iv`` (m, 2), |v| <= v_I) while the robots
        move r0 -> r1 (n, 2): detection checked continuously, escapes, hiders past their deadline."""
        dt = self.dt
        events: list[dict[str, Any]] = []
        for j, st in enumerate(self.intr):
            spec = self.sc.intruders[j]
            if st.status != "active":
                continue
            assert st.appeared is not None  # set with the status (place)
            p0 = st.xy.copy()
            p1 = p0 + clip_speed(iv[j], spec.v) * dt
            p1[0] = np.clip(p1[0], 0.0, self.c.width)
            p1[1] = np.clip(p1[1], 0.0, self.c.height if spec.kind == "hider" else math.inf)
            st.xy = p1
            self._detect(j, p0, p1, r0, r1)
            if st.status == "detected":
                assert st.detected_at is not None  # set with the status (_detect)
                events.append({"type": "detection", "intruder": j + 1, "tick": self.tick + 1,
                               "time": round(float(st.detected_at), 9), "robot": st.detected_by,
                               "x": round(float(st.xy[0]), 9), "y": round(float(st.xy[1]), 9)})
            elif spec.kind == "crosser" and p1[1] >= self.c.height:
                st.status = "escaped"
                events.append({"type": "escape", "intruder": j + 1, "tick": self.tick + 1,
                               "x": round(float(p1[0]), 9)})
            elif spec.kind == "hider" and (self.tick + 1) * dt - st.appeared > self.deadline[j]:
                st.status = "missed"
                events.append({"type": "hider_missed", "intruder": j + 1, "tick": self.tick + 1})
        return events

    def done(self) -> bool:
        finished = all(s.status in ("detected", "escaped", "missed") for s in self.intr)
        return (self.sc.runtime.stop_when_done and finished) or self.tick >= self.sc.ticks
