"""All of picket's Rerun code: one module, so the next rerun-sdk API change touches one file.

Every process logs into the same recording: application id ``picket`` and the run id as the
recording id. Each process writes its own part file (``parts/<node>.rrd``); the launcher merges
them into ``recording.rrd`` when the run ends. Live viewing (``picket run --viewer``) adds a gRPC
sink to a viewer the launcher started. Logging is batched: one ``Points2D`` for the whole swarm per
tick, one ``Scalars`` per agent per tick.

Entity layout
    world/region, world/S               static geometry
    world/robots, world/intruders       truth, batched Points2D (labels r1.., x1..)
    world/trails                        LineStrips2D of the intruders' paths
    world/crossings                     Points2D of every crossing (green intercepted, red escaped)
    metrics/W/x<j>, metrics/margin/x<j> W of (3.9)/(4.11) and ε − W
    events                              TextLog of every event
    agents/r<i>/law                     Scalars [M_i^-, M_i^+, u_i]
    agents/r<i>/belief                  Points2D of the neighbour positions robot i believes
    agents/r<i>/threat                  Points2D of its two arg-sup points on S
    agents/r<i>/staleness               Scalars: age (ticks) of each neighbour value it acts on
    world/comms, world/jams             the comms graph (links coloured by state), jam disks
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

APP_ID = "picket"

_GREEN = (40, 200, 80)
_RED = (230, 50, 50)
_BLUE = (60, 120, 230)
_ORANGE = (250, 150, 30)
_GREY = (150, 150, 150)


#: s an orphaned child (its launcher gone) gets to finish its ``finally`` blocks before it exits hard
ORPHAN_GRACE = 1.0


def install_exit_handlers() -> None:
    """SIGTERM/SIGINT -> SystemExit, so ``finally`` blocks run and file sinks get their footer.

    A child of the launcher ($PICKET_PARENT_PID) also gets a watchdog thread: once its parent is gone
    (the kernel's PR_SET_PDEATHSIG SIGTERM may find the main thread blocked, and closing the Zenoh
    session can block for good — the router lived in the launcher), it ends the process
    ORPHAN_GRACE s later whatever it is doing. Measured without it: children of a SIGKILLed
    launcher still alive 15 s later."""
    from picket.proc import PARENT_ENV

    want = os.environ.get(PARENT_ENV)
    if want and want.isdigit():
        import threading
        import time

        def _watch() -> None:
            while os.getppid() == int(want):
                time.sleep(0.1)
            time.sleep(ORPHAN_GRACE)
            os._exit(128 + signal.SIGTERM)

        threading.Thread(target=_watch, name="orphan-watchdog", daemon=True).start()

    def _h(signum: int, _frame: Any) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _h)
    signal.signal(signal.SIGINT, _h)


class _Columns:
    """Rows of one entity buffered for ``send_columns`` (0.4 µs a row instead of tens of µs a
    ``log`` call): per row a tick and a list of values (scalars), or points (and per-row colours)."""

    def __init__(self, entity: str, kind: str):
        self.entity, self.kind = entity, kind
        self.ticks: list[int] = []
        self.rows: list[np.ndarray] = []
        self.colors: list[Any] = []

    def add(self, tick: int, row: Any, colors: Any = None) -> None:
        self.ticks.append(int(tick))
        self.rows.append(np.asarray(row, float))
        if colors is not None:
            self.colors.append(colors)

    def flush(self, rr: Any, rec: Any, dt: float) -> None:
        if not self.ticks:
            return
        t = np.asarray(self.ticks)
        idx = [rr.TimeColumn("tick", sequence=t), rr.TimeColumn("sim_time", duration=t * dt)]
        if self.kind == "scalars":
            lens = [len(r) for r in self.rows]
            cols = rr.Scalars.columns(scalars=np.concatenate(self.rows)).partition(lens)
            rec.send_columns(self.entity, indexes=idx, columns=cols)
        else:
            pts = [r.reshape(-1, 2) for r in self.rows]
            lens = [len(p) for p in pts]
            cols = list(rr.Points2D.columns(positions=np.concatenate(pts)).partition(lens))
            if self.colors:
                cols += list(rr.Points2D.columns(colors=np.concatenate(self.colors)).partition(lens))
            rec.send_columns(self.entity, indexes=idx, columns=cols)
        self.ticks, self.rows, self.colors = [], [], []


class Telemetry:
    """A process's Rerun recording stream, or a no-op when disabled.

    Per-tick data (positions, scalars) is buffered and sent as columns every ``flush_every``
    ticks and at ``close()``; styles and labels that do not change are logged once, static.
    """

    def __init__(self, run_id: str, node: str, path: str | Path | None, grpc_url: str | None = None,
                 enabled: bool = True, flush_every: int = 100):
        self.node = node
        self.enabled = enabled and (path is not None or grpc_url is not None) \
            and os.environ.get("RERUN", "").lower() != "off"
        self.rec: Any = None
        self.dt = 1.0
        self.tick = 0
        self.flush_every = flush_every
        self._cols: dict[str, _Columns] = {}
        self._static_done: set[str] = set()
        if not self.enabled:
            return
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream(APP_ID, recording_id=run_id)
        sinks = []
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(path)))
        if grpc_url:
            sinks.append(rr.GrpcSink(grpc_url))
        self.rec.set_sinks(*sinks)

    # ---- time
    def set_tick(self, tick: int, dt: float) -> None:
        if self.rec is None:
            return
        if tick // self.flush_every != self.tick // self.flush_every:
            self.flush_columns()
        self.tick, self.dt = int(tick), float(dt)
        self.rec.set_time("tick", sequence=int(tick))
        self.rec.set_time("sim_time", duration=float(tick) * dt)

    def _col(self, entity: str, kind: str) -> _Columns:
        c = self._cols.get(entity)
        if c is None:
            c = self._cols[entity] = _Columns(entity, kind)
        return c

    def flush_columns(self) -> None:
        if self.rec is None:
            return
        for c in self._cols.values():
            c.flush(self.rr, self.rec, self.dt)

    def _style(self, entity: str, **fields: Any) -> None:
        """Log unchanging styles (colours, radii, labels) of an entity once, static."""
        if entity in self._static_done:
            return
        self._static_done.add(entity)
        self.rec.log(entity, self.rr.Points2D.from_fields(**fields), static=True)

    # ---- generic helpers
    def text(self, entity: str, msg: str, level: str = "INFO") -> None:
        if self.rec is None:
            return
        self.rec.log(entity, self.rr.TextLog(msg, level=level))

    def points(self, entity: str, xy: np.ndarray, labels: Sequence[str] | None = None,
               colors: Any = None, radii: float | Sequence[float] = 0.15,
               class_ids: Sequence[int] | None = None, static: bool = False) -> None:
        if self.rec is None:
            return
        self.rec.log(entity, self.rr.Points2D(np.asarray(xy, float).reshape(-1, 2), labels=labels,
                                              colors=colors, radii=radii, class_ids=class_ids),
                     static=static)

    def strips(self, entity: str, strips: list[np.ndarray], colors: Any = None, radii: float = 0.03,
               static: bool = False) -> None:
        if self.rec is None:
            return
        self.rec.log(entity, self.rr.LineStrips2D([np.asarray(s, float) for s in strips],
                                                  colors=colors, radii=radii), static=static)

    # ---- world
    def world_static(self, region_outline: np.ndarray, curve_pts: np.ndarray, eps: float,
                     n_robots: int = 0, n_intruders: int = 0, groups: list[int] | None = None,
                     marks: list[tuple[str, np.ndarray]] | None = None) -> None:
        """Static map: R, S, the robots' and intruders' styles. ``groups`` (n,): the siege ring's
        group of each robot (1: S1, 2: S2), coloured apart; ``marks``: labelled points (P1, P2)."""
        if self.rec is None:
            return
        rr = self.rr
        # 2-D views draw y downwards and ignore ViewCoordinates (rerun#1387): flip the map so
        # that y points up; logged values stay in world coordinates.
        flip = rr.Transform3D(mat3x3=[[1, 0, 0], [0, -1, 0], [0, 0, 1]])
        self.rec.log("world", flip, static=True)
        self.rec.log("agents", flip, static=True)
        self.strips("world/region", [region_outline], colors=[_GREY], radii=0.03, static=True)
        self.strips("world/S", [curve_pts], colors=[_BLUE], radii=0.08, static=True)
        self.rec.log("metrics/eps", rr.SeriesLines(names="ε", colors=[_GREY]), static=True)
        cols = [_BLUE] if groups is None else [_BLUE if g == 1 else _GREEN for g in groups]
        labels = [f"r{i + 1}" if groups is None else f"r{i + 1} (S{groups[i]})" for i in range(n_robots)]
        self._style("world/robots", labels=labels, colors=cols, radii=[0.25], class_ids=list(range(1, n_robots + 1)))
        if marks:
            self.rec.log("world/ends", rr.Points2D([m[1] for m in marks], labels=[m[0] for m in marks],
                                                   colors=[_GREY], radii=0.3), static=True)
        self._style("world/intruders", labels=[f"x{j + 1}" for j in range(n_intruders)], radii=[0.25])
        self.send_blueprint()

    def world_tick(self, robots_xy: np.ndarray, intruders_xy: np.ndarray, active: np.ndarray,
                   w: list[float], eps: float, trails: list[np.ndarray] | None,
                   threat: list[tuple[int, np.ndarray]] | None = None) -> None:
        """Per tick: robots, intruders, trails, W and ε − W per intruder; ``threat``: (intruder
        index, its arg-sup point of W on S), one batched Points2D."""
        if self.rec is None:
            return
        t = self.tick
        if threat:
            self.rec.log("world/threat", self.rr.Points2D(
                [p for _, p in threat], labels=[f"x{j + 1}: W = {w[j]:+.2f}" for j, _ in threat],
                colors=[_RED], radii=0.18))
        self._col("world/robots", "points").add(t, robots_xy)
        cols = np.asarray([_ORANGE if a else _GREY for a in active], np.uint8).reshape(-1, 3)
        self._col("world/intruders", "points").add(t, intruders_xy, cols)
        if trails is not None:
            self.strips("world/trails", trails, colors=[_ORANGE], radii=0.04)
        for j, val in enumerate(w):
            if val == val:  # not NaN
                self._col(f"metrics/W/x{j + 1}", "scalars").add(t, [val])
                self._col(f"metrics/margin/x{j + 1}", "scalars").add(t, [eps - val])
        self._col("metrics/eps", "scalars").add(t, [eps])

    LINK_COLOURS = {"up": (40, 200, 80), "delayed": (230, 210, 40), "drop": (230, 50, 50),
                    "burst": (200, 30, 120), "jam": (160, 60, 230), "partition": (250, 150, 30),
                    "range": (110, 110, 110), "dead": (60, 60, 60)}

    def comms(self, segments: list[np.ndarray], states: list[str],
              jams: list[tuple[tuple[float, float], float]]) -> None:
        """The comms graph of this tick (one LineStrips2D, coloured by link state) and the jam zones."""
        if self.rec is None:
            return
        rr = self.rr
        cols = [self.LINK_COLOURS.get(s, (255, 255, 255)) for s in states]
        self.rec.log("world/comms", rr.LineStrips2D(segments, colors=cols, radii=0.05,
                                                      labels=states if len(states) <= 12 else None))
        if jams or "world/jams" in self._static_done:
            self._static_done.add("world/jams")
            self.rec.log("world/jams", rr.Ellipses2D(centers=[c for c, _ in jams],
                                                     half_sizes=[[r, r] for _, r in jams],
                                                     colors=[(160, 60, 230)]))

    def link_counts(self, up: int, cut: int) -> None:
        """Per tick: how many directed neighbour links are up and how many a fault cuts."""
        if self.rec is None:
            return
        self._col("metrics/links/up", "scalars").add(self.tick, [up])
        self._col("metrics/links/cut", "scalars").add(self.tick, [cut])

    def crossing(self, xy: tuple[float, float], intercepted: bool, msg: str, label: str | None = None) -> None:
        """An escape attempt: a point on S, green (``label``: who intercepted) or red, and its text."""
        if self.rec is None:
            return
        self.points("world/crossings", np.asarray([xy]), colors=[_GREEN if intercepted else _RED],
                    radii=0.35, labels=[label or ("intercepted" if intercepted else "escaped")])
        self.text("events", msg, "INFO" if intercepted else "WARN")

    # ---- agents
    def agent_static(self, belief_labels: list[str] | None = None) -> None:
        if self.rec is None:
            return
        base = f"agents/{self.node}"
        self.rec.log(f"{base}/law", self.rr.SeriesLines(names=["M-", "M+", "u"]), static=True)
        if belief_labels is not None:
            self.rec.log(f"{base}/staleness", self.rr.SeriesLines(
                names=[f"age of {lb.split(':')[-1]} (ticks)" for lb in belief_labels]), static=True)
            self._style(f"{base}/belief", labels=belief_labels, colors=[_ORANGE], radii=[0.12])
        self._style(f"{base}/threat", labels=["M-", "M+"], colors=[_RED], radii=[0.1])

    def agent_tick(self, m_minus: float, m_plus: float, u: float, belief_xy: np.ndarray,
                   belief_labels: list[str], threat_xy: np.ndarray | None,
                   staleness: list[float] | None = None) -> None:
        if self.rec is None:
            return
        base = f"agents/{self.node}"
        t = self.tick
        self._col(f"{base}/law", "scalars").add(t, [m_minus, m_plus, u])
        if staleness is not None:
            self._col(f"{base}/staleness", "scalars").add(t, staleness)
        self._col(f"{base}/belief", "points").add(t, belief_xy)
        if threat_xy is not None:
            self._col(f"{base}/threat", "points").add(t, threat_xy)

    # ---- IGD (Ch. 7)
    def igd_static(self, corridor: Any, n_robots: int) -> None:
        if self.rec is None:
            return
        rr = self.rr
        flip = rr.Transform3D(mat3x3=[[1, 0, 0], [0, -1, 0], [0, 0, 1]])
        self.rec.log("world", flip, static=True)
        a = corridor.a
        self.rec.log("world/cells_grid", rr.Boxes2D(mins=[[0.0, 0.0]], sizes=[[corridor.width, corridor.height]],
                                                    colors=[_GREY]), static=True)
        self._style("world/robots", labels=[f"r{i + 1}" for i in range(n_robots)], colors=[_BLUE],
                    radii=[0.15], class_ids=list(range(1, n_robots + 1)))
        self._cell_a = a
        self.send_blueprint()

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
            self.rec.log("world/cells", rr.Boxes2D(mins=mins, sizes=np.full_like(mins, a), colors=cols,
                                                   labels=None))
            self.rec.log("world/sensing", rr.Ellipses2D(centers=core.xy, half_sizes=np.full_like(core.xy, core.c.R),
                                                        colors=[(60, 120, 230, 60)]))
        act = [k for k, s in enumerate(core.intr) if s.status in ("active", "detected", "escaped")]
        if act:
            self.rec.log("world/intruders", rr.Points2D(intruders_xy[act], radii=0.12,
                                                        colors=[_RED if core.intr[k].status == "detected" else _ORANGE
                                                                for k in act]))
        trails = getattr(self, "_itrails", None)
        if trails is None:
            trails = self._itrails = {}
        moved = False
        for k in act:  # the intruders' paths, and where each was detected
            st = core.intr[k]
            tr = trails.setdefault(k, [])
            p = [float(intruders_xy[k, 0]), float(intruders_xy[k, 1])]
            if st.status == "active" or not tr:
                if not tr or tr[-1] != p:
                    tr.append(p)
                    moved = True
            if st.status == "detected" and f"det/x{k}" not in self._static_done:
                self._static_done.add(f"det/x{k}")
                self.rec.log(f"world/detections/x{k + 1}", rr.Points2D(
                    [p], radii=0.25, colors=[_RED],
                    labels=[f"x{k + 1} detected by r{st.detected_by} at t = {st.detected_at:.2f} s"]))
        if moved:
            strips = [np.asarray(tr) for tr in trails.values() if len(tr) >= 2]
            if strips:
                self.rec.log("world/intruder_paths", rr.LineStrips2D(strips, colors=[_ORANGE], radii=0.04))

    def igd_agent(self, mode: int, payoffs: list[float], target_xy: np.ndarray) -> None:
        """A robot's game mode (0 coop, 1 non-coop, 2 absent, 3 sweep) and its payoff per move."""
        if self.rec is None:
            return
        base = f"agents/{self.node}"
        self._col(f"{base}/mode", "scalars").add(self.tick, [mode])
        if payoffs:
            self._col(f"{base}/payoff", "scalars").add(self.tick, payoffs)
        self._col(f"{base}/target", "points").add(self.tick, np.asarray(target_xy).reshape(1, 2))

    # ---- obstacle navigation (Ch. 8-10)
    def nav_static(self, core: Any) -> None:
        """The obstacles (outlines, labelled o0, o1, …), the goals, the robots' style."""
        if self.rec is None:
            return
        rr = self.rr
        outl = [np.vstack([o.outline(96), o.outline(96)[:1]]) for o in core.obstacles]
        if outl and not core.moving:
            self.rec.log("world/obstacles", rr.LineStrips2D(outl, colors=[_GREY], radii=0.03,
                                                            labels=[f"o{j}" for j in range(len(outl))]), static=True)
        self.rec.log("world/goals", rr.Points2D(core.goals, radii=0.12, colors=[_GREEN]), static=True)
        self._style("world/robots", labels=[f"r{i + 1}" for i in range(core.n)], colors=[_BLUE],
                    radii=[0.1], class_ids=list(range(1, core.n + 1)))
        self.rec.log("world/eps", rr.TextDocument(f"ε = {core.sc.robots.eps} m, μ0 = {core.sc.mu0} m, "
                                                  f"law {core.sc.robots.law}, safety {core.sc.robots.safety}"),
                     static=True)
        self.send_nav_blueprint()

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
            for i in range(core.n):
                self._col(f"metrics/clearance/r{i + 1}", "scalars").add(t, core.now_clear[i])
            self._col("metrics/min_clearance", "scalars").add(t, [float(core.now_clear.min())])
        if t % 10 == 0:
            tr = getattr(self, "_ntrails", None)
            if tr is None:
                tr = self._ntrails = [[] for _ in range(core.n)]
            for i in range(core.n):
                tr[i].append(core.xy[i].tolist())
            self.rec.log("world/paths", self.rr.LineStrips2D([np.asarray(p) for p in tr if len(p) >= 2],
                                                             colors=[_BLUE], radii=0.015))

    def nav_step(self, xy: tuple[float, float], hits: np.ndarray, step: Any) -> None:
        """A robot's switching step: the rays of its scan (robot to each hit), the switching point,
        the planned segment, and the construction's points (p1, p2, p3, p4 or the gap ends)."""
        if self.rec is None:
            return
        rr = self.rr
        base = f"agents/{self.node}"
        ok = np.isfinite(hits[:, 0])
        o = np.asarray(xy, float)
        self.rec.log(f"{base}/rays", rr.LineStrips2D([np.asarray([o, h]) for h in hits[ok]], colors=[(250, 200, 60, 90)],
                                                     radii=0.005))
        self.rec.log(f"{base}/hits", rr.Points2D(hits[ok], radii=0.02, colors=[_ORANGE]))
        sw = getattr(self, "_switch_pts", None)
        if sw is None:
            sw = self._switch_pts = []
        sw.append(o.tolist())
        self.rec.log(f"{base}/switching_points", rr.Points2D(np.asarray(sw), radii=0.05, colors=[_RED]))
        self.rec.log(f"{base}/plan", rr.Arrows2D(origins=[o], vectors=[np.asarray(step.target) - o],
                                                 colors=[_GREEN if not step.adjusted else _ORANGE],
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
        self.rec.log(f"{base}/hits", rr.Points2D(hits[ok], radii=0.02, colors=[_ORANGE]))
        self.rec.log(f"{base}/sinks", rr.Points2D(st.particles.reshape(-1, 2), radii=0.03, colors=[_GREEN]))
        F = st.F_r + st.F_a + st.F_goal
        n = float(np.hypot(*F)) or 1.0
        scale = 0.5 / n  # the resultant drawn 0.5 m long; the parts in proportion
        vecs = [st.F_r * scale, st.F_a * scale, st.F_goal * scale, F * scale]
        self.rec.log(f"{base}/forces", rr.Arrows2D(origins=[o] * 4, vectors=vecs, labels=["F_r", "F_a", "F_goal", "F"],
                                                   colors=[_RED, _GREEN, _BLUE, (240, 240, 240)], radii=0.01))
        # every force vector (11.7)/(11.8): one per visible point (red) and per sink particle (green),
        # drawn at its source, on the same scale as the resultant
        pts, parts = hits[ok], st.particles.reshape(-1, 2)
        dr = o - pts
        fr = dr / np.maximum(np.hypot(dr[:, 0], dr[:, 1]), 1e-9)[:, None] ** 3
        da = parts - o
        fa = da / np.maximum(np.hypot(da[:, 0], da[:, 1]), 1e-9)[:, None] ** 3
        self.rec.log(f"{base}/point_forces", rr.Arrows2D(
            origins=np.vstack([pts, parts]), vectors=np.vstack([fr, fa]) * scale,
            colors=[_RED] * len(pts) + [_GREEN] * len(parts), radii=0.004))
        self.rec.log(f"{base}/plan", rr.Arrows2D(origins=[o], vectors=[st.length * np.array([np.cos(st.heading),
                                                                                          np.sin(st.heading)])],
                                                 colors=[_ORANGE if st.outside_11_12 else _GREEN]))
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

    def send_nav_blueprint(self) -> None:
        if self.rec is None:
            return
        import rerun.blueprint as rrb

        bp = rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial2DView(origin="/", contents=["/world/**", "/agents/**"], name="Map"),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="/metrics/clearance", name="Clearance per robot and obstacle"),
                    rrb.TimeSeriesView(origin="/metrics/min_clearance", name="Minimum clearance"),
                    rrb.TextLogView(origin="/events", name="Events"),
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )
        self.rec.send_blueprint(bp)

    # ---- blueprint
    def send_blueprint(self) -> None:
        if self.rec is None:
            return
        import rerun.blueprint as rrb

        bp = rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial2DView(origin="/", contents=["/world/**", "/agents/*/belief",
                                                        "/agents/*/threat"], name="Map"),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="/metrics", name="W and margin"),
                    rrb.TimeSeriesView(origin="/agents", contents=["$origin/*/law"], name="Laws: M-, M+, u"),
                    rrb.TimeSeriesView(origin="/agents", contents=["$origin/*/staleness"],
                                       name="Belief age of neighbour values"),
                    rrb.TextLogView(origin="/events", name="Events"),
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )
        self.rec.send_blueprint(bp)

    def close(self) -> None:
        if self.rec is None:
            return
        try:
            self.flush_columns()
            self.rec.flush()
        finally:
            try:
                self.rec.disconnect()
            except Exception:
                pass
            self.rec = None


def merge(parts: list[Path], out: Path) -> None:
    """Merge part files into one recording with the ``rerun rrd merge`` CLI."""
    import subprocess

    exe = Path(sys.executable).with_name("rerun")
    cmd = [str(exe) if exe.exists() else "rerun", "rrd", "merge", *map(str, parts), "-o", str(out)]
    tmp = out.with_suffix(".rrd.tmp")
    cmd[-1] = str(tmp)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                   start_new_session=True, timeout=120)
    os.replace(tmp, out)


def verify(path: Path) -> tuple[bool, str]:
    """``rerun rrd verify`` on a file: (ok, output)."""
    import subprocess

    exe = Path(sys.executable).with_name("rerun")
    p = subprocess.run([str(exe) if exe.exists() else "rerun", "rrd", "verify", str(path)],
                       capture_output=True, text=True, timeout=120, start_new_session=True)
    return p.returncode == 0, (p.stdout + p.stderr).strip()


def read_entities(path: Path) -> dict[str, int]:
    """Entity path -> number of rows, read back with rerun's RrdReader (tests, reports)."""
    from rerun.chunk import RrdReader

    r = RrdReader(str(path))
    out: dict[str, int] = {}
    for c in r.stream():
        out[c.entity_path] = out.get(c.entity_path, 0) + c.num_rows
    return out


def timeline_max(path: Path, timeline: str, recording_id: str | None = None) -> int | None:
    """The largest value of a sequence timeline over every chunk of a recording file (or of one
    recording in it), read with rerun's RrdReader; None if nothing was logged on it. Works on a
    file without a footer (a hub stopped by a signal)."""
    from rerun.chunk import RrdReader

    best = None
    for c in RrdReader(str(path)).stream():
        if timeline not in c.timeline_names:
            continue
        col = c.to_record_batch().column(timeline).to_pylist()
        vals = [v for v in col if v is not None]
        if vals and (best is None or max(vals) > best):
            best = max(vals)
    return best


def recording_ids(path: Path) -> list[str]:
    from rerun.chunk import RrdReader

    return [s.recording_id for s in RrdReader(str(path)).recordings()]
