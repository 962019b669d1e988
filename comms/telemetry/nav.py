"""Telemetry of the obstacle-navigation kind (Ch. 8–11: PESA, modified PESA, trapping, the force field).

Entities
    world/obstacles, world/goals, world/eps    the obstacles (o0, o1, …; every tick when they move),
                                               the goals, and ε, μ0 and the law as text
    world/robots, world/paths                  the swarm (one Points2D) and its paths
    world/comms, world/jams, metrics/links/<state>   the comms graph (core)
    metrics/clearance/r<i>, metrics/min_clearance    clearance of robot i to each obstacle, and the minimum (m)
    events                                     TextLog of every event
    agents/r<i>/rays, hits                     its scan (robot to each hit) and the hits
    agents/r<i>/switching_points, plan, construction   the switching steps (Ch. 8–10)
    agents/r<i>/step_length                    the planned step (m)
    agents/r<i>/sinks, forces, point_forces, psi, d_min   the force field (Ch. 11)
    agents/r<i>/chain, chain_log               the switching positions passed down the chain
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from comms.telemetry.blueprint import Layout, View, framed
from comms.telemetry.core import BLUE, GREEN, GREY, ORANGE, RED, TelemetryCore
from comms.telemetry.intercept import events_view, links_view, per_robot, robot_tabs
from picket import nodes


def layout(n: int, law: str, frame: np.ndarray | None = None) -> Layout:
    """The blueprint of a run with ``n`` robots under ``law`` (vff draws ψ and d_min; the switching
    laws their step lengths); ``frame``: points ((k, 2) m) the maps show at first."""
    quiet = tuple((f"agents/r{i}/{e}", a) for i in range(1, n + 1)
                  for e, a in (("chain", "Points2D"), ("plan", "Arrows2D"), ("construction", "Points2D"),
                               ("forces", "Arrows2D")))
    maps = (View("map", "Map: obstacles, scans, plans", "/", ("+ /world/**", "+ /agents/**"),
                 hide_labels=(("world/comms", "LineStrips2D"), *quiet)),) \
        + robot_tabs(n, ("/world/obstacles", "/world/goals"))
    maps = framed(maps, frame) if frame is not None else maps
    inner = ((View("series", "Force field: ψ (rad) per robot", "/agents", per_robot(n, "psi")),
              View("series", "Force field: nearest visible point d_min (m)", "/agents", per_robot(n, "d_min")))
             if law == "vff" else
             (View("series", "Planned step length (m)", "/agents", per_robot(n, "step_length")),))
    side = (View("series", "Clearance per robot and obstacle (m)", "/metrics/clearance"),
            View("series", "Minimum clearance (m)", "/metrics", ("+ $origin/min_clearance",)),
            *inner, links_view(), events_view())
    return Layout(maps, side)


class NavLog(TelemetryCore):
    """What the obstacle-navigation world and robots log: NavTelemetry's calls beyond the core."""

    def nav_static(self, core: Any) -> None:
        """The obstacles (outlines, labelled o0, o1, …), the goals, the robots' style."""
        if self.rec is None:
            return
        rr = self.rr
        self._flip("world", "agents")
        outl = [np.vstack([o.outline(96), o.outline(96)[:1]]) for o in core.obstacles]
        if outl and not core.moving:
            self.rec.log("world/obstacles", rr.LineStrips2D(outl, colors=[GREY], radii=0.03,
                                                            labels=[f"o{j}" for j in range(len(outl))]), static=True)
        self.rec.log("world/goals", rr.Points2D(core.goals, radii=0.12, colors=[GREEN]), static=True)
        self._style("world/robots", labels=[nodes.robot(i + 1) for i in range(core.n)], colors=[BLUE],
                    radii=[0.1], class_ids=list(range(1, core.n + 1)))
        self.rec.log("world/eps", rr.TextDocument(f"ε = {core.sc.robots.eps} m, μ0 = {core.sc.mu0} m, "
                                                  f"law {core.sc.robots.law}, safety {core.sc.robots.safety}"),
                     static=True)
        frame = np.vstack([core.goals, core.xy, *[o.outline(24) for o in core.obstacles]])
        self.send_views(layout(core.n, core.sc.robots.law, frame))

    def nav_world(self, core: Any) -> None:
        """Every tick: the swarm (one Points2D), and the running clearance of every robot against
        every obstacle (one Scalars entity per robot, one series per obstacle) and the minimum."""
        if self.rec is None:
            return
        t = self.tick
        self._col("world/robots", "points").add(t, core.xy)
        if core.moving:  # moving obstacles: their outlines every tick, merged ones in one colour
            groups = [st.group for st in core.field.states]
            pal = [(150, 150, 150), (200, 120, 60), (90, 160, 200), (170, 110, 190), (110, 170, 90)]
            self.rec.log("world/obstacles", self.rr.LineStrips2D(
                [np.vstack([o.outline(48), o.outline(48)[:1]]) for o in core.obstacles], radii=0.03,
                colors=[pal[g % len(pal)] for g in groups], labels=[f"o{j} (group {g})" for j, g in enumerate(groups)]))
        if core.m:
            if "clearance names" not in self._static_done:
                self._static_done.add("clearance names")
                for i in range(core.n):
                    self.rec.log(f"metrics/clearance/r{i + 1}", self.rr.SeriesLines(
                        names=[f"r{i + 1} to o{j}" for j in range(core.m)]), static=True)
            for i in range(core.n):
                self._col(f"metrics/clearance/r{i + 1}", "scalars").add(t, core.now_clear[i])
            self._col("metrics/min_clearance", "scalars").add(t, [float(core.now_clear.min())])
        if t % 10 == 0:
            tr: list[list[list[float]]] | None = getattr(self, "_ntrails", None)
            if tr is None:
                tr = [[] for _ in range(core.n)]
                self._ntrails = tr
            for i in range(core.n):
                tr[i].append(core.xy[i].tolist())
            self.rec.log("world/paths", self.rr.LineStrips2D([np.asarray(p) for p in tr if len(p) >= 2],
                                                             colors=[BLUE], radii=0.015))

    def nav_step(self, xy: tuple[float, float], hits: np.ndarray, step: Any) -> None:
        """A robot's switching step: the rays of its scan (robot to each hit), the switching point,
        the planned segment, and the construction's points (p1, p2, p3, p4 or the gap ends)."""
        if self.rec is None:
            return
        rr = self.rr
        base = f"agents/{self.node}"
        ok = np.isfinite(hits[:, 0])
        o = np.asarray(xy, float)
        self.rec.log(f"{base}/rays", rr.LineStrips2D([np.asarray([o, h]) for h in hits[ok]],
                                                     colors=[(250, 200, 60, 90)], radii=0.005))
        self.rec.log(f"{base}/hits", rr.Points2D(hits[ok], radii=0.02, colors=[ORANGE]))
        sw: list[list[float]] | None = getattr(self, "_switch_pts", None)
        if sw is None:
            sw = []
            self._switch_pts = sw
        sw.append(o.tolist())
        self.rec.log(f"{base}/switching_points", rr.Points2D(np.asarray(sw), radii=0.05, colors=[RED]))
        self.rec.log(f"{base}/plan", rr.Arrows2D(origins=[o], vectors=[np.asarray(step.target) - o],
                                                 colors=[GREEN if not step.adjusted else ORANGE],
                                                 labels=[f"{step.rule} {step.length:.2f} m"]))
        keys_ = [k for k in ("p1", "p2", "p3", "p4", "near", "far") if k in step.info]
        if keys_:
            self.rec.log(f"{base}/construction", rr.Points2D([step.info[k] for k in keys_], labels=keys_,
                                                             radii=0.04, colors=[(180, 80, 220)]))
        self._col(f"{base}/step_length", "scalars").add(self.tick, [step.length])

    def vff_step(self, xy: tuple[float, float], hits: np.ndarray, st: Any) -> None:
        """Ch. 11 at each scan: the visible points, the sink particles, every force vector (repulsion
        red, attraction green, goal blue, resultant white, scaled to the step), and the chosen step."""
        if self.rec is None:
            return
        rr = self.rr
        base = f"agents/{self.node}"
        o = np.asarray(xy, float)
        ok = np.isfinite(hits[:, 0])
        self.rec.log(f"{base}/hits", rr.Points2D(hits[ok], radii=0.02, colors=[ORANGE]))
        self.rec.log(f"{base}/sinks", rr.Points2D(st.particles.reshape(-1, 2), radii=0.03, colors=[GREEN]))
        F = st.F_r + st.F_a + st.F_goal
        n = float(np.hypot(*F)) or 1.0
        scale = 0.5 / n  # the resultant drawn 0.5 m long; the parts in proportion
        vecs = [st.F_r * scale, st.F_a * scale, st.F_goal * scale, F * scale]
        self.rec.log(f"{base}/forces", rr.Arrows2D(origins=[o] * 4, vectors=vecs, labels=["F_r", "F_a", "F_goal", "F"],
                                                   colors=[RED, GREEN, BLUE, (240, 240, 240)], radii=0.01))
        # every force vector (11.7)/(11.8): one per visible point (red) and per sink particle (green),
        # drawn at its source, on the same scale as the resultant
        pts, parts = hits[ok], st.particles.reshape(-1, 2)
        self.rec.log(f"{base}/point_forces", rr.Arrows2D(
            origins=np.vstack([pts, parts]), vectors=np.vstack([st.terms_r, st.terms_a]) * scale,
            colors=[RED] * len(pts) + [GREEN] * len(parts), radii=0.004))
        self.rec.log(f"{base}/plan", rr.Arrows2D(origins=[o], vectors=[st.length * np.array([np.cos(st.heading),
                                                                                          np.sin(st.heading)])],
                                                 colors=[ORANGE if st.outside_11_12 else GREEN]))
        self._col(f"{base}/psi", "scalars").add(self.tick, [st.psi])
        self._col(f"{base}/d_min", "scalars").add(self.tick, [st.d_min if np.isfinite(st.d_min) else np.nan])

    def nav_chain(self, me: int, pred: int, point: tuple[float, float]) -> None:
        """A chain message: robot ``pred`` passed switching position ``point`` down to ``me``."""
        if self.rec is None:
            return
        self.rec.log(f"agents/{self.node}/chain", self.rr.Points2D([point], radii=0.04, colors=[(80, 200, 220)],
                                                                   labels=[f"from r{pred}"]))
        self.text(f"agents/{self.node}/chain_log", f"r{pred} -> r{me}: switching position "
                                                   f"({point[0]:.3f}, {point[1]:.3f})", "DEBUG")


class NavTelemetry(NavLog, TelemetryCore):
    """The Rerun stream of an obstacle-navigation run's process: the core and this kind's logging calls."""


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.TelemetryStream] = NavTelemetry
