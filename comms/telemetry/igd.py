"""Telemetry of the IGD kind (Ch. 7).

Entities
    world/cells_grid                     the corridor's outline (static)
    world/cells                          every cell, coloured by the time since its last scan (every 5 ticks)
    world/sensing, world/robots          the robots' sensing disks and positions (truth)
    world/intruders, world/intruder_paths, world/detections/x<j>   the intruders, their paths, detections
    world/comms, world/jams, metrics/links/<state>                 the comms graph (core)
    events                               TextLog of every event
    agents/r<i>/mode                     its game: 0 coop, 1 non-coop, 2 absent, 3 sweep, 4 deploy
    agents/r<i>/payoff                   its payoff per move, of its last decision
    agents/r<i>/target                   the cell centre it heads for
    agents/r<i>/belief                   where it believes its teammates are (their last-known cells)
    agents/x<j>/velocity, target, speed, decisions    each intruder's decision (core)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from comms.telemetry.blueprint import Layout, View, framed
from comms.telemetry.core import BLUE, GREY, ORANGE, RED, TelemetryCore
from comms.telemetry.intercept import events_view, intruder_targets, links_view, per_robot, robot_tabs, swarm_map
from picket import nodes

#: the value of agents/r<i>/mode per game (agents/igd/robot.py MODE_*)
MODE_LEGEND = "0 coop, 1 non-coop, 2 absent, 3 sweep, 4 deploy"


def layout(n: int, width: float = 0.0, height: float = 0.0, m: int = 0) -> Layout:
    """The blueprint of a run with ``n`` robots and ``m`` intruders in a ``width`` × ``height``
    corridor (m)."""
    maps = (swarm_map("Map: cells by scan age, robots, intruders", n, intruder_targets(m)),) \
        + robot_tabs(n, ("/world/cells_grid", "/world/cells"))
    if width > 0 and height > 0:
        maps = framed(maps, np.asarray([[0.0, 0.0], [width, height]]))
    side = (View("series", f"IGD mode ({MODE_LEGEND})", "/agents", per_robot(n, "mode")),
            View("series", "r1: payoff per move of its last decision", "/agents", ("+ $origin/r1/payoff",)),
            links_view(), events_view())
    return Layout(maps, side)


class IgdLog(TelemetryCore):
    """What the IGD world and robots log: IgdTelemetry's calls beyond the core."""

    def igd_static(self, corridor: Any, n_robots: int, n_intruders: int = 0) -> None:
        if self.rec is None:
            return
        rr = self.rr
        self._flip("world", "agents")
        self.rec.log("world/cells_grid", rr.Boxes2D(mins=[[0.0, 0.0]], sizes=[[corridor.width, corridor.height]],
                                                    colors=[GREY]), static=True)
        self._style("world/robots", labels=[nodes.robot(i + 1) for i in range(n_robots)], colors=[BLUE],
                    radii=[0.15], class_ids=list(range(1, n_robots + 1)))
        self.send_views(layout(n_robots, corridor.width, corridor.height, n_intruders))

    def igd_world(self, core: Any, intruders_xy: np.ndarray) -> None:
        """Robots, sensing disks, intruders, and every cell coloured by the time since its last scan."""
        if self.rec is None:
            return
        rr = self.rr
        t = self.tick
        self._col("world/robots", "points").add(t, core.xy)
        if t % 5 == 0:
            age = np.where(np.isfinite(core.last_scan), core.time - core.last_scan, 1e9)
            shade = np.clip(age / (4 * core.sc.epoch), 0, 1)
            cols = np.stack([(60 + 190 * shade), (200 - 150 * shade), 80 + 0 * shade], axis=1).astype(np.uint8)
            a = core.c.a
            mins = core.c.centres - a / 2
            self.rec.log("world/cells", rr.Boxes2D(mins=mins, sizes=np.full_like(mins, a), colors=cols))
            self.rec.log("world/sensing", rr.Ellipses2D(centers=core.xy, half_sizes=np.full_like(core.xy, core.c.R),
                                                        colors=[(60, 120, 230, 60)]))
        act = [k for k, s in enumerate(core.intr) if s.status in ("active", "detected", "escaped")]
        if act:
            self.rec.log("world/intruders", rr.Points2D(intruders_xy[act], radii=0.12,
                                                        colors=[RED if core.intr[k].status == "detected" else ORANGE
                                                                for k in act]))
        self._igd_paths(core, intruders_xy, act)

    def _igd_paths(self, core: Any, intruders_xy: np.ndarray, act: list[int]) -> None:
        """The intruders' paths, and where each was detected (once)."""
        rr = self.rr
        trails = self.__dict__.setdefault("_itrails", {})
        moved = False
        for k in act:
            st = core.intr[k]
            tr = trails.setdefault(k, [])
            p = [float(intruders_xy[k, 0]), float(intruders_xy[k, 1])]
            if (st.status == "active" or not tr) and (not tr or tr[-1] != p):
                tr.append(p)
                moved = True
            if st.status == "detected" and f"det/x{k}" not in self._static_done:
                self._static_done.add(f"det/x{k}")
                self.rec.log(f"world/detections/x{k + 1}", rr.Points2D(
                    [p], radii=0.25, colors=[RED],
                    labels=[f"x{k + 1} detected by r{st.detected_by} at t = {st.detected_at:.2f} s"]))
        if moved:
            strips = [np.asarray(tr) for tr in trails.values() if len(tr) >= 2]
            if strips:
                self.rec.log("world/intruder_paths", rr.LineStrips2D(strips, colors=[ORANGE], radii=0.04))

    def igd_agent(self, mode: int, payoffs: list[float], target_xy: np.ndarray,
                  belief: dict[int, np.ndarray] | None = None) -> None:
        """A robot's decision at an epoch: its game ``mode`` (MODE_LEGEND), its payoff per move,
        the cell centre it heads for (m) and ``belief``: teammate index -> where it believes that
        teammate is (its last-known cell's centre, m)."""
        if self.rec is None:
            return
        base = f"agents/{self.node}"
        if f"{base}/mode" not in self._static_done:
            self._static_done.add(f"{base}/mode")
            self.rec.log(f"{base}/mode", self.rr.SeriesLines(names=f"{self.node} mode"), static=True)
        self._col(f"{base}/mode", "scalars").add(self.tick, [mode])
        if payoffs:
            self._col(f"{base}/payoff", "scalars").add(self.tick, payoffs)
        self._col(f"{base}/target", "points").add(self.tick, np.asarray(target_xy).reshape(1, 2))
        if belief:
            js = sorted(belief)
            self.rec.log(f"{base}/belief", self.rr.Points2D(
                np.asarray([belief[j] for j in js], float).reshape(-1, 2), radii=0.1, colors=[ORANGE],
                labels=[f"{self.node}: r{j}?" for j in js]))


class IgdTelemetry(IgdLog, TelemetryCore):
    """The Rerun stream of an IGD run's process: the core and this kind's logging calls."""


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.TelemetryStream] = IgdTelemetry
