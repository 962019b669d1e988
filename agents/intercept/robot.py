"""The robot node: what robot i knows, and its decision each tick. Transport-agnostic.

Robot i learns its own coordinate and (after t0) the intruder's position from the world's
observation, and its neighbours' coordinates c_j, |j - i| <= k, **from those neighbours** over the
link (NEIGHBOUR_STATE), so that comms faults act on them. A neighbour value it did not receive this
tick stays at its last received value (stale); before anything arrives it is the deployment plan
(the resolved start positions), which every robot knows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.intercept.laws import InterceptInput, LawOutput
from agents.intercept.registry import LAWS, NEEDS_CELL, SIEGE_LAWS
from agents.intercept.siege import SiegeInput
from agents.peers import PeerInbox
from comms import keys
from comms.mavlink import mav
from picket import nodes
from picket.scenarios.intercept import Scenario


@dataclass
class Belief:
    c: float
    tick: int  # tick of the value; -1 = the deployment plan
    received: int = 0


class RobotNode(PeerInbox):
    def __init__(self, sc: Scenario, run_id: str, index: int, telemetry: Any = None):
        self.sc = sc
        self.run_id = run_id
        self.i = index
        self.name = nodes.robot(index)
        self.n, self.k = sc.robots.n, sc.robots.k
        self.curve = sc.build_curve()
        self.law = LAWS.get(sc.robots.law)
        self.siege = sc.robots.law in SIEGE_LAWS
        self.ring = sc.ring() if self.siege else None
        self.seen: tuple[tuple[float, float], ...] = ()
        self.tel = telemetry
        self.neighbours = [j for j in range(index - self.k, index + self.k + 1)
                           if j != index and 1 <= j <= self.n]
        self.beliefs: dict[int, Belief] = {j: Belief(float(sc.robots.start[j - 1]), -1)
                                          for j in self.neighbours}
        self.tick = -1
        self.c = float(sc.robots.start[index - 1])
        self.u = 0.0
        self.xy = (0.0, 0.0)
        self.intruder: tuple[float, float] | None = None
        self.intruder_vi = sc.intruders[0].v_max
        self._init_inbox()
        self.stale_uses = 0  # neighbour values used that were not of the current tick
        self.last: LawOutput | None = None
        self.dead: set[int] = set()
        self.cell: tuple[float, float] | None = None  # fixed at t0 for cell_guard
        if self.tel is not None:
            self.tel.agent_static([f"{self.name}:r{j}" for j in sorted(self.beliefs)])

    # ---- keys this node uses
    # ---- tick protocol
    def on_obs(self, msgs: list[Any]) -> list[tuple[str, list[Any]]]:
        """The world's observation for a new tick: update own state, tell the neighbours."""
        intr = None
        seen: list[tuple[float, float]] = []
        vis: list[float] = []
        for m in msgs:
            typ = m.get_type()
            if typ == "PICKET_TICK":
                self.tick = m.tick
            elif typ == "ROBOT_OBS":
                self.c, self.xy = float(m.c), (float(m.x), float(m.y))
            elif typ == "INTRUDER_SIGHTING":
                # Ch. 3-4 have one intruder: follow the first one still in the run.
                if m.status == mav.PICKET_NODE_ALIVE and _ok(m.x, m.y) and 1 <= m.intruder <= len(self.sc.intruders):
                    seen.append((float(m.x), float(m.y)))  # Ch. 6: every intruder counts
                    vis.append(self.sc.intruders[m.intruder - 1].v_max)
                    if intr is None:
                        intr = (float(m.x), float(m.y))
                        self.intruder_vi = self.sc.intruders[m.intruder - 1].v_max
            elif typ == "NODE_STATUS" and m.status != mav.PICKET_NODE_ALIVE and 2 <= m.node <= self.n + 1:
                self.dead.add(m.node - 1)  # robot i has system id 1 + i
            elif typ == "NODE_STATUS" and 2 <= m.node <= self.n + 1:  # back (restarted)
                self.dead.discard(m.node - 1)
        self.intruder = intr
        self.seen = tuple(seen)
        if vis and self.siege:
            self.intruder_vi = max(vis)
        self._advance_inbox()
        st = mav.MAVLink_neighbour_state_message(self.tick, self.i, mav.PICKET_NODE_ALIVE, self.c,
                                                 self.xy[0], self.xy[1], 0.0, float(self.u))
        return [(self.state_key(), [st])]

    def _take(self, j: int, m: Any) -> None:
        if j not in self.beliefs or not _ok(m.c):
            return
        b = self.beliefs[j]
        if m.tick >= b.tick:
            b.c, b.tick = float(m.c), int(m.tick)
            b.received += 1

    def _known_peer(self, j: int) -> bool:
        return j in self.beliefs

    def _accept(self, j: int, m: Any) -> bool:
        return m.get_type() == "NEIGHBOUR_STATE" and m.index == j

    def decide(self) -> list[tuple[str, list[Any]]]:
        """The law's command for the current tick (u = 0 before the intruder is visible)."""
        flags = 0
        if self.intruder is None:
            out = None
            self.u = 0.0
        else:
            c = {j: b.c for j, b in self.beliefs.items()}
            c[self.i] = self.c
            self.stale_uses += sum(1 for b in self.beliefs.values() if b.tick != self.tick)
            if self.cell is None and self.sc.robots.law in NEEDS_CELL:
                lo = 0.0 if self.i == 1 else (c[self.i - 1] + self.c) / 2.0
                hi = self.curve.length if self.i == self.n else (c[self.i + 1] + self.c) / 2.0
                self.cell = (lo, hi)
            if self.ring is not None:  # a siege law (self.siege)
                r = self.sc.robots
                sin = SiegeInput(self.i, self.n, self.sc.m1, c, self.seen, r.v_max, self.intruder_vi, r.eta,
                                 r.d_r or 2.0 * self.ring.radius, r.s2_sign, r.sup_step)
                out = self.law(sin, self.ring, self.sc.dt)
            else:
                inp = InterceptInput(self.i, self.n, self.k, c, self.intruder, self.sc.robots.v_max,
                                     self.intruder_vi, self.sc.robots.sup_step, self.cell)
                out = self.law(inp, self.curve, self.sc.dt)
            self.u = float(out.u)
            flags = out.flags
        self.last = out
        if self.tel is not None:
            self.tel.set_tick(self.tick, self.sc.dt)
            js = sorted(self.beliefs)
            bxy = self.curve.point(np.asarray([self.beliefs[j].c for j in js])).reshape(-1, 2)
            mm = out.m_minus if out is not None else math.nan
            mp = out.m_plus if out is not None else math.nan
            thr = None
            if out is not None and out.role == "active":
                thr = self.curve.point(np.asarray([out.s_minus, out.s_plus])).reshape(-1, 2)
            age = [float(self.tick - self.beliefs[j].tick) for j in js]
            self.tel.agent_tick(mm, mp, self.u, bxy, [f"{self.name}:r{j}" for j in js], thr, age)
        cmd = mav.MAVLink_curve_cmd_message(self.tick, self.u, flags)
        return [(keys.cmd(self.run_id, self.name), [cmd])]

    def zero_command(self) -> list[Any]:
        """The "stop" command of the current tick: zero speed along S."""
        return [mav.MAVLink_curve_cmd_message(max(0, int(self.tick or 0)), 0.0, 0)]

    def result(self) -> dict[str, Any]:
        return {"node": self.name, "neighbours": [nodes.robot(j) for j in self.neighbours],
                "received": {nodes.robot(j): b.received for j, b in self.beliefs.items()},
                "stale_uses": self.stale_uses, "last_tick": self.tick}


def _ok(*v: float) -> bool:
    return all(math.isfinite(x) for x in v)


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.RobotNode] = RobotNode
