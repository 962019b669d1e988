"""Telemetry of the intercepting and siege kinds (Ch. 3–6).

Entities
    world/region, world/S, world/ends    static geometry (R, S; P1, P2 of a siege ring)
    world/robots, world/intruders        truth, one batched Points2D each (labels r1.., x1..)
    world/trails, world/threat           the intruders' paths; the arg-sup point of W per intruder
    world/crossings                      every crossing (green intercepted, red escaped)
    world/comms, world/jams              the comms graph (coloured by link state), jam disks
    metrics/W/x<j>, metrics/margin/x<j>  W of (3.9)/(4.11) and ε − W; metrics/eps
    metrics/links/<state>                directed links per state per tick (core.LINK_COLOURS)
    events                               TextLog of every event
    agents/r<i>/law                      Scalars [M_i^-, M_i^+, u_i]
    agents/r<i>/belief                   the neighbour positions robot i believes
    agents/r<i>/threat                   its two arg-sup points on S
    agents/r<i>/staleness                age (ticks) of each neighbour value it acts on
    agents/x<j>/velocity, target, speed, decisions    each intruder's decision (core)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from comms.telemetry.blueprint import Layout, View, framed
from comms.telemetry.core import BLUE, GREEN, GREY, ORANGE, RED, TelemetryCore
from picket import nodes

#: robots that get a "belief against truth" tab of their own (the map shows them all)
ROBOT_TABS = 6


def robot_tabs(n: int, geometry: tuple[str, ...]) -> tuple[View, ...]:
    """One map per robot (the first ROBOT_TABS): the truth of the swarm and the intruders beside
    everything robot i believes and decides (agents/r<i>/**)."""
    truth = tuple(f"+ {g}" for g in geometry) + ("+ /world/robots", "+ /world/intruders")
    return tuple(View("map", f"r{i}: belief vs truth", "/", truth + (f"+ /agents/r{i}/**",))
                 for i in range(1, min(n, ROBOT_TABS) + 1))


def per_robot(n: int, leaf: str, sign: str = "+") -> tuple[str, ...]:
    return tuple(f"{sign} /agents/r{i}/{leaf}" for i in range(1, n + 1))


def swarm_map(name: str, n: int, quiet: tuple[tuple[str, str], ...] = ()) -> View:
    """The whole swarm: truth, comms, every robot's and intruder's decisions; the beliefs are in
    the robot tabs (n·(n−1) labelled belief points would bury the truth), and the labels of the
    comms graph and of ``quiet`` entities (entity, archetype) are hidden."""
    return View("map", name, "/", ("+ /world/**", "+ /agents/**", *per_robot(n, "belief", "-")),
                hide_labels=(("world/comms", "LineStrips2D"), *quiet))


def events_view() -> View:
    return View("text", "Events and decisions", "/", ("+ /events/**", "+ /agents/**"))


def links_view() -> View:
    return View("series", "Links by state (up, dropped, jammed, …)", "/metrics/links")


def intruder_targets(m: int) -> tuple[tuple[str, str], ...]:
    """The intruders' target labels (the swarm maps hide them: they sit on the crossings' labels)."""
    return tuple((f"agents/x{j}/target", "Points2D") for j in range(1, m + 1))


def layout(n: int, frame: np.ndarray | None = None, m: int = 0) -> Layout:
    """The blueprint of a run with ``n`` robots and ``m`` intruders; ``frame``: points ((k, 2) m)
    the maps show at first."""
    threats = (("world/threat", "Points2D"), ("world/intruders", "Points2D"),  # the crossings name them
               *((f"agents/r{i}/threat", "Points2D") for i in range(1, n + 1)), *intruder_targets(m))
    maps = (swarm_map("Map: truth, threats, comms", n, threats),) \
        + robot_tabs(n, ("/world/S", "/world/region"))
    maps = framed(maps, frame) if frame is not None else maps
    side = (View("series", "W and margin ε − W", "/metrics",
                 ("+ $origin/W/**", "+ $origin/margin/**", "+ $origin/eps")),
            View("series", "Laws: M-, M+, u", "/agents", per_robot(n, "law")),
            View("series", "Belief age of neighbour values (ticks)", "/agents", per_robot(n, "staleness")),
            links_view(), events_view())
    return Layout(maps, side)


class InterceptLog(TelemetryCore):
    """What the Ch. 3–6 world and robots log: InterceptTelemetry's calls beyond the core."""

    def world_static(self, region_outline: np.ndarray, curve_pts: np.ndarray, eps: float,
                     n_robots: int = 0, n_intruders: int = 0, groups: list[int] | None = None,
                     marks: list[tuple[str, np.ndarray]] | None = None) -> None:
        """Static map: R, S, the robots' and intruders' styles. ``groups`` (n,): the siege ring's
        group of each robot (1: S1, 2: S2), coloured apart; ``marks``: labelled points (P1, P2)."""
        if self.rec is None:
            return
        rr = self.rr
        self._flip("world", "agents")
        self.strips("world/region", [region_outline], colors=[GREY], radii=0.03, static=True)
        self.strips("world/S", [curve_pts], colors=[BLUE], radii=0.08, static=True)
        self.rec.log("metrics/eps", rr.SeriesLines(names="ε", colors=[GREY]), static=True)
        cols = [BLUE] if groups is None else [BLUE if g == 1 else GREEN for g in groups]
        labels = [f"r{i + 1}" if groups is None else f"r{i + 1} (S{groups[i]})" for i in range(n_robots)]
        self._style("world/robots", labels=labels, colors=cols, radii=[0.25], class_ids=list(range(1, n_robots + 1)))
        if marks:
            self.rec.log("world/ends", rr.Points2D([m[1] for m in marks], labels=[m[0] for m in marks],
                                                   colors=[GREY], radii=0.3), static=True)
        self._style("world/intruders", labels=[nodes.intruder(j + 1) for j in range(n_intruders)], radii=[0.25])
        self.send_views(layout(n_robots, np.vstack([region_outline, curve_pts]), n_intruders))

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
                colors=[RED], radii=0.18))
        self._col("world/robots", "points").add(t, robots_xy)
        cols = np.asarray([ORANGE if a else GREY for a in active], np.uint8).reshape(-1, 3)
        self._col("world/intruders", "points").add(t, intruders_xy, cols)
        if trails is not None:
            self.strips("world/trails", trails, colors=[ORANGE], radii=0.04)
        for j, val in enumerate(w):
            if val == val:  # not NaN
                self._col(f"metrics/W/x{j + 1}", "scalars").add(t, [val])
                self._col(f"metrics/margin/x{j + 1}", "scalars").add(t, [eps - val])
        self._col("metrics/eps", "scalars").add(t, [eps])

    def crossing(self, xy: tuple[float, float], intercepted: bool, msg: str, label: str | None = None) -> None:
        """An escape attempt: a point on S, green (``label``: who intercepted) or red, and its text."""
        if self.rec is None:
            return
        self.points("world/crossings", np.asarray([xy]), colors=[GREEN if intercepted else RED],
                    radii=0.35, labels=[label or ("intercepted" if intercepted else "escaped")])
        self.text("events", msg, "INFO" if intercepted else "WARN")

    def agent_static(self, belief_labels: list[str] | None = None) -> None:
        if self.rec is None:
            return
        base = f"agents/{self.node}"
        self.rec.log(f"{base}/law", self.rr.SeriesLines(names=[f"{self.node} M-", f"{self.node} M+",
                                                               f"{self.node} u"]), static=True)
        if belief_labels is not None:
            self.rec.log(f"{base}/staleness", self.rr.SeriesLines(
                names=[f"{self.node}: age of {lb.split(':')[-1]}" for lb in belief_labels]), static=True)
            self._style(f"{base}/belief", labels=belief_labels, colors=[ORANGE], radii=[0.12])
        self._style(f"{base}/threat", labels=[f"{self.node} M-", f"{self.node} M+"], colors=[RED], radii=[0.1])

    def agent_tick(self, m_minus: float, m_plus: float, u: float, belief_xy: np.ndarray,
                   belief_labels: list[str], threat_xy: np.ndarray | None,
                   staleness: list[float] | None = None) -> None:
        """Robot i's law internals this tick (Ch. 3–6): M_i^-, M_i^+ (3.6)/(4.5), its control u_i,
        the neighbour positions it acts on (belief, (k, 2) m), its arg-sup points (threat, (2, 2) m)
        and the age of each neighbour value (ticks)."""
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


class InterceptTelemetry(InterceptLog, TelemetryCore):
    """The Rerun stream of an intercepting or siege run's process: the core and this kind's logging calls."""


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.TelemetryStream] = InterceptTelemetry
