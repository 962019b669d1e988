"""The IGD intruder node (igd.md): it waits for its appearance time, then — knowing the robots'
current positions — picks the entry with the least detection risk by eq. 7.16/7.19 (the point of
∂L1 farthest from every robot; a hider: the cell farthest from every robot), tells the world
(INTRUDER_ENTRY), and crosses straight to ∂L2 at v_I (a hider stays, or creeps away from the
nearest robot at v_I). ``random_entry`` picks the entry uniformly from (seed, intruder) instead;
``scripted`` enters at its first waypoint and visits the others in order; ``plugin`` asks a class
of the scenario's Python file (docs/plugins.md: ``entry(robots_xy)`` and ``act(obs)``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.intruders import PolicyGuard, load_plugin
from agents.peers import NoPeers
from comms import keys
from comms.mavlink import mav
from picket import nodes, rng
from picket.corridor import least_risk_cell, least_risk_entry


@dataclass(frozen=True)
class IgdIntruderContext:
    """What an IGD intruder plug-in is told at start: the corridor (picket.corridor.Corridor; m),
    its kind ("crosser" | "hider"), speed bound v (m/s), the run's seed, its index (1-based), dt (s)."""

    corridor: Any
    kind: str
    v: float
    seed: int
    index: int
    dt: float


@dataclass(frozen=True)
class IgdIntruderObs:
    """One tick for a plug-in: time t (s), its position xy (2,) m, the robots' positions (n, 2) m."""

    t: float
    xy: np.ndarray
    robots_xy: np.ndarray


class IgdIntruderNode(NoPeers):
    def __init__(self, sc: Any, run_id: str, index: int, telemetry: Any = None):
        self.sc = sc
        self.run_id = run_id
        self.j = index
        self.name = nodes.intruder(index)
        self.spec = sc.intruders[index - 1]
        self.c = sc.corridor.build()
        self.tick = -1
        self.placed = False
        self.status = "waiting"
        self.wp = 1  # scripted: the next waypoint
        self.plugin: Any = None  # a plug-in policy's object (docs/plugins.md): entry(robots_xy), act(obs)
        self.guard = PolicyGuard(self.spec.v)
        self.tel = telemetry
        self._note: str | None = None  # a decision to log (its entry)
        if telemetry is not None:
            telemetry.intruder_static()
        if self.spec.policy == "plugin":
            cls = load_plugin(self.spec.plugin, self.spec.plugin_class)
            if not callable(getattr(cls, "entry", None)):
                raise TypeError(f"IGD plug-in class {self.spec.plugin_class!r} has no entry(robots_xy) method")
            self.plugin = cls(IgdIntruderContext(self.c, self.spec.kind, self.spec.v, sc.seed, index, sc.dt))

    def subscriptions(self) -> list[tuple[str, bool]]:
        return [(keys.obs(self.run_id, self.name), False), (keys.ctl(self.run_id), False)]

    def on_obs(self, msgs: list[Any]) -> list[tuple[str, list[Any]]]:
        n = self.sc.n_robots
        rxy = np.zeros((n, 2))
        pos = None
        t = 0.0
        for m in msgs:
            typ = m.get_type()
            if typ == "PICKET_TICK":
                self.tick, t = m.tick, m.time_us * 1e-6
            elif typ == "ROBOT_TRUTH" and 1 <= m.index <= n:
                rxy[m.index - 1] = (m.x, m.y)
            elif typ == "INTRUDER_SIGHTING" and m.intruder == self.j:
                pos = np.asarray([m.x, m.y]) if m.status == mav.PICKET_NODE_ALIVE else None
        out: list[Any] = []
        spec = self.spec
        if not self.placed and t + 1e-9 >= spec.appear:
            if spec.policy == "scripted":
                entry = (float(spec.waypoints[0][0]), float(spec.waypoints[0][1]))
            elif spec.policy == "plugin":  # an entry that fails is the middle of the bottom edge
                entry = self._plugin_entry(rxy)
            elif spec.kind == "crosser":
                if spec.policy == "least_risk":
                    x = least_risk_entry(self.c, rxy)
                else:
                    x = rng.uniform(self.sc.seed, "igd.entry", self.j) * self.c.width
                entry = (x, 0.0)
            else:
                if spec.policy == "least_risk":
                    cell = least_risk_cell(self.c, rxy)
                else:
                    cell = int(rng.uniform(self.sc.seed, "igd.entry", self.j) * self.c.n_cells)
                entry = tuple(self.c.centre(cell))
            out.append(mav.MAVLink_intruder_entry_message(self.tick, float(entry[0]), float(entry[1])))
            self.placed = True
            pos = np.asarray(entry)
            self._note = f"({spec.kind}, {spec.policy}) enters at ({entry[0]:.2f}, {entry[1]:.2f})"
        vx = vy = 0.0
        if self.placed and pos is not None and spec.policy == "plugin":
            vx, vy = self.guard.velocity(lambda: self.plugin.act(IgdIntruderObs(t, pos.copy(), rxy.copy())))
        elif self.placed and pos is not None and spec.policy == "scripted" and self.wp < len(spec.waypoints):
            d = np.asarray(spec.waypoints[self.wp], float) - pos
            dist = float(np.hypot(*d))
            if dist <= spec.v * self.sc.dt + 1e-12:
                self.wp += 1
            step = min(spec.v, dist / self.sc.dt)
            if dist > 1e-12:
                vx, vy = d[0] / dist * step, d[1] / dist * step
        elif self.placed and pos is not None:
            if spec.kind == "crosser":
                vy = spec.v
            elif spec.creep:
                d = pos - rxy[int(np.argmin(np.hypot(*(rxy - pos).T)))]
                nrm = float(np.hypot(*d))
                if nrm > 1e-12:
                    vx, vy = d[0] / nrm * spec.v, d[1] / nrm * spec.v
        out.append(mav.MAVLink_velocity_cmd_message(self.tick, float(vx), float(vy)))
        if self.tel is not None and pos is not None:
            self.tel.set_tick(self.tick, self.sc.dt)
            goal = None if spec.kind != "crosser" or spec.policy in ("plugin", "scripted") else (pos[0], self.c.height)
            self.tel.intruder_decision(pos, (vx, vy), goal, self._note)
            self._note = None
        return [(keys.cmd(self.run_id, self.name), out)]

    def _plugin_entry(self, rxy: np.ndarray) -> tuple[float, float]:
        """The plug-in's entry point (m); one that raises or is not finite counts as a policy
        error, and the intruder enters at the middle of the bottom edge."""
        self.guard.ticks += 1
        try:
            e = self.plugin.entry(rxy.copy())
            x, y = float(e[0]), float(e[1])
            if math.isfinite(x) and math.isfinite(y):
                return x, y
        except Exception:
            pass
        self.guard.errors += 1
        return self.c.width / 2, 0.0

    def zero_command(self) -> list[Any]:
        """The "stop" command of the current tick: zero velocity."""
        return [mav.MAVLink_velocity_cmd_message(max(0, int(self.tick or 0)), 0.0, 0.0)]

    def result(self) -> dict[str, Any]:
        return {"node": self.name, "kind": self.spec.kind, "appear": self.spec.appear, "last_tick": self.tick,
                **self.guard.report()}


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.AgentNode] = IgdIntruderNode
