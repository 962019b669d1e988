"""The world node: the lock-step protocol around :class:`WorldCore`, transport-agnostic.

Tick protocol (one tick t):
  1. ``observations()``: the world sends each live node its observation batch on
     ``obs/<node>``: PICKET_TICK, then ROBOT_OBS and INTRUDER_SIGHTING (robots, after t0) or
     INTRUDER_SIGHTING of itself and ROBOT_TRUTH of every robot (intruders).
  2. Robots exchange NEIGHBOUR_STATE among themselves (agents/intercept/robot.py), then each live node
     answers with its command batch on ``cmd/<node>`` (CURVE_CMD / VELOCITY_CMD for tick t).
  3. ``integrate(missing)``: commands that did not arrive by the deadline are recorded as events
     and treated as zero; the world integrates dt and detects crossings.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from comms import keys
from comms.faults import FaultTimeline
from comms.mavlink import mav
from picket import nodes
from picket.scenarios.intercept import Scenario
from world.fault_apply import FaultApplier
from world.intercept.sim import WorldCore
from world.kinematics import impossible

STATUS_ALIVE = mav.PICKET_NODE_ALIVE
STATUS_FAILED = mav.PICKET_NODE_FAILED
STATUS_EXITED = mav.PICKET_NODE_EXITED


#: Points of an intruder's trail kept for drawing; beyond, the trail is thinned by half.
TRAIL_MAX = 4000


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


@dataclass
class TickRecord:
    tick: int
    c: list[float]
    xi: list[list[float]]

    def row(self) -> dict[str, Any]:
        """Its row of results/trajectory.json."""
        return {"tick": self.tick, "c": self.c, "xi": self.xi}


class WorldNode(FaultApplier):
    def __init__(self, sc: Scenario, run_id: str, emit: Callable[[dict[str, Any]], None],
                 telemetry: Any = None):
        self.sc = sc
        self.run_id = run_id
        self.core: WorldCore = WorldCore(sc)
        self.emit = emit
        self.tel = telemetry
        self.n, self.m = self.core.n, self.core.m
        self.robots = [nodes.robot(i) for i in range(1, self.n + 1)]
        self.intruders = [nodes.intruder(j) for j in range(1, self.m + 1)]
        self._u = np.zeros(self.n)
        self._compliant = np.zeros(self.n, bool)
        self._vi = np.zeros((self.m, 2))
        self._answering_key: tuple[bytes, bytes] | None = None
        self._answering: frozenset[str] = frozenset()
        self._got: set[str] = set()
        self.missing_commands: dict[str, int] = {}
        self.bad_commands = 0
        self.impossible_commands: dict[str, int] = {}
        self.stale_commands = 0
        #: called with each tick's row (TickRecord.row; the process shell streams them to
        #: trajectory.json); nothing per tick is kept in memory, so a run of any length has a flat footprint
        self.on_record: Callable[[dict[str, Any]], None] | None = None
        self._digest = hashlib.sha256()
        self._trails: list[list[list[float]]] = [[list(map(float, p))] for p in self.core.state.xi]
        # ---- comms faults: the same pure timeline the robots' links use
        self.table = nodes.sysid_table(self.n, self.m)
        self.sysid_of = {v: k for k, v in self.table.items()}
        self.faults = FaultTimeline(sc.seed, sc.dt, sc.faults)
        self._init_faults()
        self.link_view: dict[str, dict[str, int]] = {}  # "rj->ri" -> state -> ticks
        self.pairs = [(nodes.robot(a), nodes.robot(b)) for a in range(1, self.n + 1)
                      for b in range(1, self.n + 1) if a != b and abs(a - b) <= self.core.k]
        if self.tel is not None:
            curve, ring = self.core.curve, self.core.ring
            self.tel.set_tick(0, sc.dt)
            self.tel.world_static(self.core.region.outline(),
                                  curve.point(np.linspace(0, curve.length, 400)), sc.robots.eps,
                                  self.n, self.m,
                                  groups=[1 if i < sc.m1 else 2 for i in range(self.n)] if sc.siege else None,
                                  marks=[("P1", ring.point(0.0)), ("P2", ring.point(ring.L))]
                                  if ring is not None else None)

    # ---- 1. observations
    def observations(self) -> list[tuple[str, list[Any]]]:
        core, st = self.core, self.core.state
        t = st.tick
        fault_frames = self._apply_faults(t, st.failed)
        self._comms_view(self.core.robot_xy(), self.core.state.failed)
        tus = int(round(t * self.sc.dt * 1e6))
        vis = core.visible()
        xy = core.robot_xy()
        out: list[tuple[str, list[Any]]] = []
        sightings = []
        if vis:
            for j in range(self.m):
                status = STATUS_ALIVE if st.active[j] else STATUS_EXITED
                sightings.append(mav.MAVLink_intruder_sighting_message(
                    t, j + 1, status, float(st.xi[j, 0]), float(st.xi[j, 1]),
                    float(st.vi[j, 0]), float(st.vi[j, 1])))
        for i in range(self.n):
            if st.failed[i]:
                continue
            msgs = [mav.MAVLink_picket_tick_message(t, tus, 1 + len(sightings) + len(fault_frames),
                                                    1 if vis else 0),
                    mav.MAVLink_robot_obs_message(t, i + 1, STATUS_ALIVE, float(st.c[i]),
                                                  float(xy[i, 0]), float(xy[i, 1]), 0.0, float(st.u[i]))]
            out.append((keys.obs(self.run_id, self.robots[i]), msgs + fault_frames + sightings))
        truth = [mav.MAVLink_robot_truth_message(t, i + 1, STATUS_FAILED if st.failed[i] else STATUS_ALIVE,
                                                 float(st.c[i]), float(xy[i, 0]), float(xy[i, 1]))
                 for i in range(self.n)]
        for j in range(self.m):
            if not st.active[j]:
                continue
            me = mav.MAVLink_intruder_sighting_message(
                t, j + 1, STATUS_ALIVE, float(st.xi[j, 0]), float(st.xi[j, 1]),
                float(st.vi[j, 0]), float(st.vi[j, 1]))
            msgs = [mav.MAVLink_picket_tick_message(t, tus, 1 + len(truth), 1 if vis else 0), me] + truth
            out.append((keys.obs(self.run_id, self.intruders[j]), msgs))
        self._u[:] = 0.0
        self._compliant[:] = False
        self._vi[:] = 0.0
        self._got = set()
        return out

    def expected(self) -> frozenset[str]:
        """The nodes whose command of this tick has not come yet: the robots not failed and the
        intruders still active. Asked after every arrival, so the set of who answers at all is
        rebuilt only when ``failed`` or ``active`` changed (it was O(N²) a tick at N = 100)."""
        st = self.core.state
        key = (st.failed.tobytes(), st.active.tobytes())
        if key != self._answering_key:
            self._answering_key = key
            self._answering = frozenset([self.robots[i] for i in range(self.n) if not st.failed[i]]
                                        + [self.intruders[j] for j in range(self.m) if st.active[j]])
        return self._answering - self._got

    # ---- 2. commands
    def on_command(self, sender: str, msgs: list[Any]) -> bool:
        """Take a command batch. Returns True when it answered the current tick."""
        t = self.core.state.tick
        took = False
        for m in msgs:
            typ = m.get_type()
            if typ == "HEARTBEAT":
                continue
            if getattr(m, "tick", -1) != t:
                self.stale_commands += 1
                continue
            if typ == "CURVE_CMD" and nodes.is_robot(sender):
                i = nodes.index_of(sender) - 1
                if not _finite(m.u) or not 0 <= i < self.n:
                    self.bad_commands += 1
                    continue
                if impossible(m.u, self.sc.robots.v_max):  # counted, dropped: this tick's u is 0
                    self.impossible_commands[sender] = self.impossible_commands.get(sender, 0) + 1
                    self._u[i] = 0.0
                    took = True
                    continue
                self._u[i] = m.u
                self._compliant[i] = bool(m.flags & mav.PICKET_CMD_COMPLIANT)
                took = True
            elif typ == "VELOCITY_CMD" and nodes.is_intruder(sender):
                j = nodes.index_of(sender) - 1
                if not _finite(m.vx, m.vy) or not 0 <= j < self.m:
                    self.bad_commands += 1
                    continue
                self._vi[j] = (m.vx, m.vy)
                took = True
        if took:
            self._got.add(sender)
        return took

    # ---- 3. integration
    def integrate(self, missing: AbstractSet[str]) -> list[dict[str, Any]]:
        core = self.core
        t = core.state.tick
        events: list[dict[str, Any]] = []
        for node in sorted(missing):
            self.missing_commands[node] = self.missing_commands.get(node, 0) + 1
            ev = {"type": "command_missing", "tick": t, "node": node}
            events.append(ev)
        crossings = core.step(self._u, self._compliant, self._vi)
        for cr in crossings:
            events.append(cr.as_event())
        st = core.state
        for j in range(self.m):
            if st.active[j] or crossings and any(c.intruder == j + 1 for c in crossings):
                tr = self._trails[j]
                tr.append([float(st.xi[j, 0]), float(st.xi[j, 1])])
                if len(tr) > TRAIL_MAX:  # drawn every 10 ticks: keep it bounded (every other point)
                    del tr[1:-1:2]
        rec = TickRecord(st.tick, [float(v) for v in st.c], [[float(a), float(b)] for a, b in st.xi])
        self._digest.update(repr((rec.tick, rec.c, rec.xi)).encode())
        if self.on_record is not None:
            self.on_record(rec.row())
        w = core.track_w()
        for ev in events:
            self.emit(ev)
        if self.tel is not None:
            self.tel.set_tick(st.tick, self.sc.dt)
            trails = None
            if st.tick % 10 == 0 or crossings or core.done():  # trails grow: not every tick
                trails = [np.asarray(tr) for tr in self._trails]
            thr = [(j, core.curve.point(core.w[j].last_s)) for j in range(self.m)
                   if st.active[j] and core.w[j].last_s == core.w[j].last_s]
            self.tel.world_tick(core.robot_xy(), st.xi, st.active, w, self.sc.robots.eps, trails, thr)
            for cr in crossings:
                verdict = (f"intercepted by {', '.join(f'r{i}' for i in cr.within)}" if cr.intercepted
                           else "ESCAPED")
                self.tel.crossing((cr.x, cr.y), cr.intercepted,
                                  f"x{cr.intruder} crossed S at s={cr.s:.3f} m, t={cr.time:.3f} s: "
                                  f"{verdict}, margin {cr.margin:+.3f} m, robots within ε: {cr.within}",
                                  f"x{cr.intruder} {verdict}")
            for ev in events:
                if ev["type"] == "command_missing":
                    self.tel.text("events", f"tick {ev['tick']}: no command from {ev['node']} (zero used)",
                                  "WARN")
        return events

    def done(self) -> bool:
        return self.core.done()

    def log_link_table(self) -> None:
        """At the end: the per-link counts of the link model, as one text entry of the recording."""
        if self.tel is None or not self.link_view:
            return
        rows = [f"{k}: " + ", ".join(f"{s} {n}" for s, n in sorted(v.items()))
                for k, v in sorted(self.link_view.items())]
        self.tel.text("events", "link model per link (ticks):\n" + "\n".join(rows), "INFO")

    # ---- results
    def result(self) -> dict[str, Any]:
        core = self.core
        crossings = [c.as_event() for c in core.crossings]
        w_flags = []
        for j, st in enumerate(core.w):
            w_flags.append({"intruder": j + 1, "rises": st.rises, "max_rise": st.max_rise, "climb": st.climb,
                            "first_rise_tick": st.first_rise_tick, "rose": st.rises > 0,
                            "W_max": st.w_max, "W_min": st.w_min})
        return {
            "ticks": core.tick,
            "sim_time": core.time,
            "crossings": crossings,
            "escapes": sum(1 for c in core.crossings if not c.intercepted),
            "intercepted": sum(1 for c in core.crossings if c.intercepted),
            "not_crossed": [j + 1 for j in range(self.m) if core.state.active[j]],
            "condition_t0": core.conditions_t0(),
            "W": w_flags,
            "W_rose": any(f["rose"] for f in w_flags),
            **self.fault_summary(),
            "bad_commands": self.bad_commands,
            "impossible_commands": self.impossible_commands,
            "stale_commands": self.stale_commands,
        }

    def trajectory_digest(self) -> str:
        """SHA-256 over every tick's (tick, c, xi), updated as the run goes."""
        return self._digest.hexdigest()


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.WorldNode] = WorldNode
