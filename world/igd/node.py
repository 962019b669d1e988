"""The IGD world node: the lock-step protocol of world/intercept/node.py around :class:`IgdWorldCore`."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from collections.abc import Set as AbstractSet
from typing import TYPE_CHECKING, Any

import numpy as np

from comms import keys
from comms.mavlink import mav
from picket import nodes
from picket.scenarios.igd import IgdScenario
from world.fault_apply import FaultApplier
from world.igd.sim import IgdWorldCore
from world.kinematics import impossible


class IgdWorldNode(FaultApplier):
    def __init__(self, sc: IgdScenario, run_id: str, emit: Callable[[dict[str, Any]], None],
                 telemetry: Any = None):
        self.core: IgdWorldCore = IgdWorldCore(sc)
        self.n, self.m = self.core.n, self.core.m
        self._init_world(sc, run_id, emit, telemetry, self.n, self.m)  # faults: comm range + the timeline
        self.draw_out_of_range = False  # pairs out of the comm range are no link at all
        self._rv = np.zeros((self.n, 2))
        self._iv = np.zeros((self.m, 2))
        self._got: set[str] = set()
        self.missing_commands: dict[str, int] = {}
        self.impossible_commands: dict[str, int] = {}
        self._digest = hashlib.sha256()
        self.trajectory: list[Any] = []
        if self.tel is not None:
            self.tel.set_tick(0, sc.dt)
            self.tel.igd_static(self.core.c, self.n, len(sc.intruders))

    def observations(self) -> list[tuple[str, list[Any]]]:
        core = self.core
        t = core.tick
        frames = self._apply_faults(t, core.failed)
        if self.tel is not None:
            self._comms_view(core.xy, core.failed)
        tus = int(round(t * self.sc.dt * 1e6))
        out = []
        for i in range(self.n):
            if core.failed[i]:
                continue
            x, y = core.xy[i]
            msgs = [mav.MAVLink_picket_tick_message(t, tus, 1 + len(frames), 0),
                    mav.MAVLink_robot_obs_message(t, i + 1, mav.PICKET_NODE_ALIVE, 0.0, float(x), float(y), 0.0, 0.0)]
            out.append((keys.obs(self.run_id, self.robots[i]), msgs + frames))
        truth = [mav.MAVLink_robot_truth_message(t, i + 1, mav.PICKET_NODE_FAILED if core.failed[i]
                                                 else mav.PICKET_NODE_ALIVE, 0.0, float(core.xy[i, 0]),
                                                 float(core.xy[i, 1])) for i in range(self.n)]
        for j, st in enumerate(core.intr):
            if st.status not in ("waiting", "active"):
                continue
            alive = mav.PICKET_NODE_ALIVE if st.status == "active" else mav.PICKET_NODE_FAILED
            me = mav.MAVLink_intruder_sighting_message(t, j + 1, alive, float(np.nan_to_num(st.xy[0])),
                                                       float(np.nan_to_num(st.xy[1])), 0.0, 0.0)
            out.append((keys.obs(self.run_id, self.intruders[j]),
                        [mav.MAVLink_picket_tick_message(t, tus, 1 + len(truth), 0), me] + truth))
        self._rv[:] = 0.0
        self._iv[:] = 0.0
        self._got = set()
        return out

    def expected(self) -> set[str]:
        exp = {self.robots[i] for i in range(self.n) if not self.core.failed[i]}
        exp |= {self.intruders[j] for j, st in enumerate(self.core.intr) if st.status in ("waiting", "active")}
        return exp - self._got

    def on_command(self, sender: str, msgs: list[Any]) -> bool:
        t = self.core.tick
        took = False
        for m in msgs:
            if getattr(m, "tick", -1) != t:
                continue
            typ = m.get_type()
            if typ == "VELOCITY_CMD" and math.isfinite(m.vx) and math.isfinite(m.vy):
                if nodes.is_robot(sender) and impossible(math.hypot(m.vx, m.vy), self.sc.robots.v):
                    self.impossible_commands[sender] = self.impossible_commands.get(sender, 0) + 1
                    self._rv[nodes.index_of(sender) - 1] = (0.0, 0.0)  # counted, dropped: 0 this tick
                elif nodes.is_robot(sender):
                    self._rv[nodes.index_of(sender) - 1] = (m.vx, m.vy)
                else:
                    self._iv[nodes.index_of(sender) - 1] = (m.vx, m.vy)
                took = True
            elif typ == "INTRUDER_ENTRY" and nodes.is_intruder(sender) and math.isfinite(m.x) and math.isfinite(m.y):
                j = nodes.index_of(sender) - 1
                if self.core.place(j, (m.x, m.y)):
                    st = self.core.intr[j]
                    self.emit({"type": "intruder_appears", "tick": t, "intruder": j + 1,
                               "x": round(float(st.xy[0]), 9), "y": round(float(st.xy[1]), 9)})
                    if st.status == "detected":
                        assert st.entry is not None  # set by place
                        self.emit({"type": "detection", "intruder": j + 1, "tick": t, "time": st.detected_at,
                                   "robot": st.detected_by, "x": st.entry[0], "y": st.entry[1]})
        if took:
            self._got.add(sender)
        return took

    def integrate(self, missing: AbstractSet[str]) -> list[dict[str, Any]]:
        t = self.core.tick
        events = [{"type": "command_missing", "tick": t, "node": n} for n in sorted(missing)]
        for n in missing:
            self.missing_commands[n] = self.missing_commands.get(n, 0) + 1
        events += self.core.step(self._rv, self._iv)
        self._digest.update(repr((self.core.tick, self.core.xy.round(12).tolist(),
                                  [s.status for s in self.core.intr])).encode())
        for ev in events:
            self.emit(ev)
        if self.tel is not None:
            self.tel.set_tick(self.core.tick, self.sc.dt)
            ixy = np.asarray([s.xy for s in self.core.intr])
            self.tel.igd_world(self.core, ixy)
            for ev in events:
                level = "WARN" if ev["type"] == "escape" else "DEBUG" if ev["type"] == "scan" else "INFO"
                self.tel.text("events", f"tick {ev['tick']}: {ev}", level)
        return events

    def done(self) -> bool:
        return self.core.done()

    def result(self) -> dict[str, Any]:
        core = self.core
        intr = [{"intruder": j + 1, "kind": self.sc.intruders[j].kind, "status": s.status,
                 "appear": self.sc.intruders[j].appear, "appeared": s.appeared, "entry": s.entry,
                 "detected_at": s.detected_at, "detected_by": s.detected_by} for j, s in enumerate(core.intr)]
        det = sum(1 for s in core.intr if s.status == "detected")
        return {"kind": "igd", "ticks": core.tick, "sim_time": core.time, "intruders": intr,
                "detected": det, "escapes": sum(1 for s in core.intr if s.status in ("escaped", "missed")),
                "periods": core.periods, "scans": core.scans, "epoch_s": self.sc.epoch,
                "cells": {"scans": core.cell_scans.tolist(), "last_by": core.last_by.tolist()},
                "mean_epochs_per_period": (float(np.mean([p["epochs"] for p in core.periods]))
                                           if core.periods else None),
                "epochs_ended": core.epochs_ended, "co_locations": core.co_locations,
                "intercepted": det,
                "impossible_commands": self.impossible_commands,
                **self.fault_summary()}

    def trajectory_digest(self) -> str:
        return self._digest.hexdigest()

    def log_link_table(self) -> None:
        pass


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.WorldNode] = IgdWorldNode
