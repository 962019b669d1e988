"""The IGD robot node (and the sweeping baseline): transport-agnostic, like agents/robot.py.

Every tick the robot tells its teammates where it is (NEIGHBOUR_STATE); at each decision epoch it
also shares what it knows of the scans (SCAN_SET own / known, LAST_SCAN) and which teammates it
hears (LINK_STATE). It waits for the arrival of every live teammate's frames of the tick — the
comms model (range 2R plus any injected fault) decides at this receiver what gets through — then:

- link state: a link is up when a frame from j was delivered within ``link_timeout`` ticks;
- its component: the connected component of up-links (its own, and the LINK_STATE it got);
- mode: cooperative with a non-trivial component, non-cooperative alone, Alg. 7.2 (head for the
  centre) when alone and a teammate is absent (nothing heard for ``absent_timeout``);
- move: the joint action of the component (cooperative) or its best response to its teammates'
  predicted moves (non-cooperative), from agents/igd/game.py.

Between epochs it drives at speed v to the chosen cell's centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.igd.game import (Knowledge, Weights, absent_move, components, joint_action, link_up,
                             noncoop_move, payoffs, predicted_targets)
from agents.peers import PeerInbox
from comms import keys
from comms.mavlink import mav
from picket import nodes
from picket.corridor import scanned_cell

MODE_COOP, MODE_NONCOOP, MODE_ABSENT, MODE_SWEEP = 0, 1, 2, 3
MODE_NAMES = {MODE_COOP: "coop", MODE_NONCOOP: "noncoop", MODE_ABSENT: "absent", MODE_SWEEP: "sweep"}


def _bits(cells: set[int]) -> list[int]:
    out = [0] * 64
    for c in cells:
        out[c // 8] |= 1 << (c % 8)
    return out


def _cells(bits: Any) -> set[int]:
    return {8 * k + b for k, v in enumerate(bits) for b in range(8) if v >> b & 1}


@dataclass
class Teammate:
    cell: int
    heard: int | None = None  # last tick a frame was delivered
    own: set[int] | None = None
    known: set[int] | None = None
    last_scan: np.ndarray | None = None
    up_mask: int = 0
    mask_tick: int = -1


class IgdRobotNode(PeerInbox):
    def __init__(self, sc: Any, run_id: str, index: int, telemetry: Any = None):
        self.sc = sc
        self.run_id = run_id
        self.i = index
        self.name = nodes.robot(index)
        self.c = sc.corridor.build()
        self.n = sc.n_robots
        self.tel = telemetry
        r = sc.robots
        self.w = Weights(r.w1, r.w2, r.w3, r.w4)
        self.ep = sc.epoch_ticks
        self.neighbours = [j for j in range(1, self.n + 1) if j != index]
        start = list(r.start)
        self.team = {j: Teammate(start[j - 1]) for j in self.neighbours}
        self.tick = -1
        self.xy = tuple(self.c.centre(start[index - 1]))
        self.cell = start[index - 1]
        self.target = self.cell
        self.mine: set[int] = set()
        self.known: set[int] = set()
        self.last_scan = np.full(self.c.n_cells, -math.inf)
        self.period = 0
        self.mode = MODE_SWEEP if r.policy == "sweep" else MODE_COOP
        self.modes = {name: 0 for name in MODE_NAMES.values()}
        self.dead: set[int] = set()
        self._init_inbox()
        self.epochs = 0
        self.last_payoffs: list[float] = []
        self.last_joint: dict[int, int] = {}  # the component's joint action, as this robot computed it
        self.mode_log: list[tuple[int, str, tuple[int, ...]]] = []  # (tick, mode, component)
        self.joint_log: dict[int, dict[int, int]] = {}  # tick -> the joint action it computed
        self.tol = 0.5 * r.v * sc.dt + 1e-9

    # ---- the interface of agents/process.py and the engine
    def subscriptions(self) -> list[tuple[str, bool]]:
        subs = [(keys.obs(self.run_id, self.name), False), (keys.ctl(self.run_id), False)]
        return subs + [(keys.nbr_idx(self.run_id, j), True) for j in self.neighbours]

    def state_key(self) -> str:
        return keys.nbr_idx(self.run_id, self.i)

    def _epoch(self) -> bool:
        return self.tick % self.ep == 0

    def on_obs(self, msgs: list[Any]) -> list[tuple[str, list[Any]]]:
        for m in msgs:
            t = m.get_type()
            if t == "PICKET_TICK":
                self.tick = m.tick
            elif t == "ROBOT_OBS":
                self.xy = (float(m.x), float(m.y))
            elif t == "NODE_STATUS" and m.status != mav.PICKET_NODE_ALIVE and 2 <= m.node <= self.n + 1:
                self.dead.add(m.node - 1)
        self.cell = self.c.cell_of(np.asarray(self.xy))
        sc = scanned_cell(self.c, np.asarray(self.xy), self.tol)
        if sc is not None:
            self.mine.add(sc)
            self.known.add(sc)
            self.last_scan[sc] = self.tick * self.sc.dt
        self._period_check()
        self._advance_inbox()
        # what it shares this tick, kept as sent: every member of a component computes the joint
        # action from the same snapshots
        self._sent = (set(self.mine), set(self.known), self.last_scan.copy(), self.cell)
        out = [mav.MAVLink_neighbour_state_message(self.tick, self.i, mav.PICKET_NODE_ALIVE, 0.0,
                                                   self.xy[0], self.xy[1], 0.0, 0.0)]
        if self._epoch() and self.mode != MODE_SWEEP:
            out.append(mav.MAVLink_scan_set_message(self.tick, self.i, self.period, 0, _bits(self.mine)))
            out.append(mav.MAVLink_scan_set_message(self.tick, self.i, self.period, 1, _bits(self.known)))
            for first in range(0, self.c.n_cells, 48):
                ls = [0] * 48
                for k in range(48):
                    cell = first + k
                    if cell < self.c.n_cells and self.last_scan[cell] > -math.inf:
                        ls[k] = int(round(self.last_scan[cell] / self.sc.dt)) + 1
                out.append(mav.MAVLink_last_scan_message(self.tick, self.i, first, ls))
            mask = sum(1 << (j - 1) for j in self.neighbours if self._up(j))
            out.append(mav.MAVLink_link_state_message(self.tick, self.i, mask))
        return [(self.state_key(), out)]

    def _period_check(self) -> None:
        if len(self.known) >= self.c.n_cells:  # a monitoring period ends: scan sets reset
            self.period += 1
            self.mine, self.known = set(), set()
            for tm in self.team.values():
                tm.own, tm.known = None, None

    def _up(self, j: int) -> bool:
        return j not in self.dead and link_up(self.tick, self.team[j].heard,
                                              self.sc.robots.link_timeout_epochs * self.ep)

    def _take(self, j: int, m: Any) -> None:
        tm = self.team.get(j)
        if tm is None:
            return
        t = m.get_type()
        tm.heard = max(tm.heard if tm.heard is not None else -1, int(m.tick))
        if t == "NEIGHBOUR_STATE" and math.isfinite(m.x) and math.isfinite(m.y):
            tm.cell = self.c.cell_of(np.asarray([m.x, m.y]))
        elif t == "SCAN_SET":
            cells = {c for c in _cells(m.bits) if c < self.c.n_cells}
            if m.period < self.period:
                return
            if m.period > self.period:  # a teammate closed the period: so do we
                self.period = int(m.period)
                self.mine, self.known = set(), set()
                for other in self.team.values():
                    other.own, other.known = None, None
            if m.which == 0:
                tm.own = cells
            else:
                tm.known = cells
        elif t == "LAST_SCAN":
            if tm.last_scan is None:
                tm.last_scan = np.full(self.c.n_cells, -math.inf)
            for k, v in enumerate(m.scan_tick):
                cell = m.first_cell + k
                if v and cell < self.c.n_cells:
                    tm.last_scan[cell] = (v - 1) * self.sc.dt
        elif t == "LINK_STATE":
            tm.up_mask, tm.mask_tick = int(m.up_mask), int(m.tick)

    def _known_peer(self, j: int) -> bool:
        return j in self.team

    def _accept(self, j: int, m: Any) -> bool:
        return getattr(m, "robot", getattr(m, "index", j)) == j

    # ---- decisions
    def _knowledge(self) -> Knowledge:
        """i's knowledge at this epoch: its own scans, and the teammates' scan sets and last-scan
        times as last shared (fresh from the robots it heard this tick: the shared scan sets of
        the cooperative game; last-known otherwise)."""
        team_cells: set[int] = set()
        last = self.last_scan.copy()
        for tm in self.team.values():
            team_cells |= tm.known or set()
            if tm.last_scan is not None:
                last = np.maximum(last, tm.last_scan)
        self.known |= team_cells
        positions = {self.i: self.cell}
        positions.update({j: tm.cell for j, tm in self.team.items() if j not in self.dead})
        return Knowledge(me=self.i, mine=set(self.mine), team=team_cells - self.mine,
                         last_scan=last, positions=positions)

    def _shared(self, r: int) -> tuple[set[int], set[int], np.ndarray, int]:
        """Member r's shared data of this tick: (own scans, known scans, last-scan times, cell)."""
        if r == self.i:
            return self._sent
        tm = self.team[r]
        last = tm.last_scan if tm.last_scan is not None else np.full(self.c.n_cells, -math.inf)
        return (set(tm.own or set()), set(tm.known or set()), last, tm.cell)

    def _member_payoffs(self, comp: list[int], now: float) -> tuple[dict[int, list[float]], dict[int, int]]:
        """Every member's payoffs (7.23), rebuilt by the same formula from the same shared data
        (what each member sent this tick): r's own scan set for μ2, the union of the other members'
        known sets for μ3, the latest last-scan time over the members for μ4."""
        data = {r: self._shared(r) for r in comp}
        last = np.maximum.reduce([d[2] for d in data.values()])
        positions = {r: d[3] for r, d in data.items()}
        u = {}
        for r in comp:
            own = data[r][0]
            others: set[int] = set()
            for q in comp:
                if q != r:
                    others |= data[q][1]
            kr = Knowledge(me=r, mine=own, team=others - own, last_scan=last, positions=positions)
            u[r] = payoffs(self.c, kr, now, self.sc.robots.lam, self.w, self.sc.robots.mu4)
        return u, positions

    def _component(self) -> list[int]:
        edges = [(self.i, j) for j in self.neighbours if self._up(j)]
        for j, tm in self.team.items():
            if self._up(j):
                edges += [(j, q) for q in range(1, self.n + 1) if tm.up_mask >> (q - 1) & 1 and q != j]
        for comp in components(range(1, self.n + 1), edges):
            if self.i in comp:
                return [r for r in comp if r not in self.dead]
        return [self.i]

    def _sweep_target(self) -> int:
        """The standard sweeping baseline: one line of 3 robots per block, boustrophedon over the
        block's columns, one column per epoch, no comms."""
        line = (self.i - 1) // 3
        row = (self.i - 1) % 3
        cols = self.c.cols // max(1, self.n // 3)
        e = self.tick // self.ep
        period = max(1, 2 * (cols - 1))
        off = e % period
        off = off if off < cols else period - off
        return self.c.cell(row, line * cols + off)

    def _decide_epoch(self) -> None:
        sc = self.sc
        now = self.tick * sc.dt
        if self.mode == MODE_SWEEP:
            self.target = self._sweep_target()
            self.modes["sweep"] += 1
            return
        comp = self._component()
        absent = [j for j in self.neighbours if j in self.dead or not link_up(  # never heard: from t = 0
            self.tick, self.team[j].heard if self.team[j].heard is not None else 0,
            sc.robots.absent_timeout_epochs * self.ep)]
        kn = self._knowledge()
        if len(comp) > 1:
            self.mode = MODE_COOP
            u, positions = self._member_payoffs(comp, now)
            ja = joint_action(self.c, comp, u, positions, sc.robots.exhaustive_limit)
            self.last_joint = dict(ja)
            if all(r == self.i or self.team[r].heard == self.tick for r in comp):
                self.joint_log[self.tick] = dict(ja)  # every member's data of this tick at hand
            move = ja[self.i]
            self.last_payoffs = list(u[self.i])
        elif absent and self.cell != self.c.centre_cell():
            self.mode = MODE_ABSENT
            move = absent_move(self.c, self.cell)
            self.last_payoffs = []
        else:
            self.mode = MODE_NONCOOP
            views = {}
            for j, tm in self.team.items():
                if j in self.dead:
                    continue
                views[j] = Knowledge(me=j, mine=set(tm.own or set()), team=set(kn.mine) | set(tm.known or set()),
                                     last_scan=kn.last_scan if tm.last_scan is None else np.maximum(kn.last_scan, tm.last_scan),
                                     positions=kn.positions)
            pred = predicted_targets(self.c, self.i, views, now, sc.robots.lam, self.w, sc.robots.mu4)
            move = noncoop_move(self.c, kn, pred, now, sc.robots.lam, self.w, sc.robots.mu4)
            self.last_payoffs = payoffs(self.c, kn, now, sc.robots.lam, self.w, sc.robots.mu4,
                                        {c for r, c in pred.items()})
        t = self.c.move_target(self.cell, move)
        self.target = t if t is not None else self.cell
        self.modes[MODE_NAMES[self.mode]] += 1
        self.mode_log.append((self.tick, MODE_NAMES[self.mode], tuple(comp)))

    def decide(self) -> list[tuple[str, list[Any]]]:
        if self._epoch():
            self._decide_epoch()
            self.epochs += 1
            if self.tel is not None:
                self.tel.set_tick(self.tick, self.sc.dt)
                self.tel.igd_agent(self.mode, self.last_payoffs, self.c.centre(self.target))
        goal = self.c.centre(self.target)
        d = goal - np.asarray(self.xy)
        dist = float(np.hypot(*d))
        v = self.sc.robots.v
        vel = (0.0, 0.0) if dist < 1e-12 else tuple(d / dist * min(v, dist / self.sc.dt))
        cmd = mav.MAVLink_velocity_cmd_message(self.tick, float(vel[0]), float(vel[1]))
        return [(keys.cmd(self.run_id, self.name), [cmd])]

    def result(self) -> dict[str, Any]:
        return {"node": self.name, "epochs": self.epochs, "modes": dict(self.modes),
                "mode_log": [list(x) for x in self.mode_log],
                "periods": self.period, "last_tick": self.tick,
                "heard": {nodes.robot(j): tm.heard for j, tm in self.team.items()}}
