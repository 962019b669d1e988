"""The IGD robot node (and the sweeping baseline): transport-agnostic, like agents/intercept/robot.py.

Every tick the robot tells its teammates where it is (NEIGHBOUR_STATE). An epoch of
``epoch_ticks`` ticks is a consensus round of ``relay_ticks`` ticks, then one move:

- tick t0 (the epoch's first): the robot takes its *snapshot* — what it knows of the scans
  (SCAN_SET own / known, LAST_SCAN), whom it hears and where it is (LINK_STATE), where it last knew
  each teammate to be (TEAM_CELLS, agents/igd/records.py; not under ``outsiders = "ignore"``) — and
  sends it;
- ticks t0+1 … t0+relay_ticks: it relays the snapshots of t0 it received from teammates (frames
  keep the originator's robot id and tick), so a snapshot crosses a chain of n robots in n − 2
  relay ticks;
- it decides as soon as it holds the t0 snapshot of every member of its component (the closure of
  the t0 link masks, ``game.closure``); else at t0+relay_ticks with the members whose snapshot
  came (a link can be "up" by its timeout while out of range: flooding gives every member of a
  truly connected group the same snapshots, so they still agree). It holds still until the round
  is over (a robot that decided early would break the links at exactly 2R that carry the relay),
  then drives at speed v to the chosen cell's centre.

The decision: link state (a link is up when a frame from j was delivered within ``link_timeout``
ticks); mode — cooperative with a non-trivial component, non-cooperative alone, Alg. 7.2 (head for
the centre) when alone and a teammate is absent (nothing heard for ``absent_timeout``); move —
the joint action of the component computed from the members' t0 snapshots, the same data at every
member (cooperative), or its best response to its teammates' predicted moves (non-cooperative),
from agents/igd/game.py; in every mode μ1 keeps cells free for the teammates outside the component
by the ``outsiders`` rule (agents/igd/outside.py).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.igd.deploy import assign_slots, step_count, step_towards, wander_move
from agents.igd.frames import SNAP_TYPES, Snapshot, Teammate, bits, cells_of, part, relay_copy
from agents.igd.game import (
    Knowledge,
    Weights,
    absent_move,
    closure,
    joint_action,
    knowledge,
    link_up,
    noncoop_move,
    payoffs,
    predicted_targets,
    sequence_gaps,
)
from agents.igd.outside import counted
from agents.igd.records import TeamRecords
from agents.peers import PeerInbox
from comms import keys
from comms.mavlink import mav
from picket import nodes
from picket.corridor import scanned_cell

MODE_COOP, MODE_NONCOOP, MODE_ABSENT, MODE_SWEEP, MODE_DEPLOY = 0, 1, 2, 3, 4
MODE_NAMES = {MODE_COOP: "coop", MODE_NONCOOP: "noncoop", MODE_ABSENT: "absent", MODE_SWEEP: "sweep",
              MODE_DEPLOY: "deploy"}


class IgdRobotNode(TeamRecords, PeerInbox):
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
        self.relay = sc.relay_ticks
        self.prefer_high = sc.robots.tie_break == "high"
        self.outsiders = r.outsiders  # teammates outside the component: agents/igd/outside.py
        self.team_frames = self.outsiders != "ignore"  # TEAM_CELLS in the snapshot
        self.n_chunks = (self.c.n_cells + 47) // 48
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
        self.mode_log: list[tuple[int, str, tuple[int, ...]]] = []  # (decision tick, mode, component)
        self.joint_log: dict[int, dict[int, int]] = {}  # epoch start t0 -> joint action (complete data)
        self.snaps: dict[int, dict[int, Snapshot]] = {}  # t0 -> robot -> its snapshot of t0
        self._relay_out: list[tuple[Any, Any]] = []  # (key, frame) of others' t0 snapshots, to pass on
        self._relayed: set[tuple[Any, ...]] = set()
        self._decided = -1  # the t0 of the last epoch decided
        self.relayed_frames = 0
        self._seq: dict[int, int] = {}  # per teammate: the MAVLink sequence number last received
        self.seq_gaps = {j: 0 for j in self.neighbours}  # frames missing from the sequence (lost)
        self.frames_in = {j: 0 for j in self.neighbours}
        self.multi_hop: set[int] = set()  # epochs (t0) whose component was not a clique
        self.late_decisions = 0  # epochs decided at the round's end, a member's snapshot missing
        self.tol = 0.5 * r.v * sc.dt + 1e-9
        # deployment (7.1.1, eq. 7.17, Prop. 7.1): poisson -> wander, line, diagonal, then the game
        self.phase = "wander" if r.deployment == "poisson" and r.policy == "igd" else "igd"
        self.slots: dict[int, int] = {}  # robot -> slot of the line / diagonal formation
        self.schedule = (0, 0)  # epochs at which the line is formed and the game starts
        self.deploy_log: list[tuple[int, str]] = []  # (t0, phase) at every deployment epoch
        self.deployed_at: int | None = None if self.phase != "igd" else 0

    # ---- the interface of agents/process.py and the engine
    @property
    def t0(self) -> int:
        """The first tick of the current epoch."""
        return self.tick - self.tick % self.ep

    def on_obs(self, msgs: list[Any]) -> list[tuple[str, list[Any]]]:
        for m in msgs:
            t = m.get_type()
            if t == "PICKET_TICK":
                self.tick = m.tick
            elif t == "ROBOT_OBS":
                self.xy = (float(m.x), float(m.y))
            elif t == "NODE_STATUS" and m.status != mav.PICKET_NODE_ALIVE and 2 <= m.node <= self.n + 1:
                self.dead.add(m.node - 1)
            elif t == "NODE_STATUS" and 2 <= m.node <= self.n + 1:  # back (restarted)
                self.dead.discard(m.node - 1)
        self.cell = self.c.cell_of(np.asarray(self.xy))
        sc = scanned_cell(self.c, np.asarray(self.xy), self.tol)
        if sc is not None:
            self.mine.add(sc)
            self.known.add(sc)
            self.last_scan[sc] = self.tick * self.sc.dt
        self._period_check()
        self._advance_inbox()
        out = [mav.MAVLink_neighbour_state_message(self.tick, self.i, mav.PICKET_NODE_ALIVE, 0.0,
                                                   self.xy[0], self.xy[1], 0.0, 0.0)]
        phase = self.tick % self.ep
        if self.mode != MODE_SWEEP:
            if phase == 0:
                out += self._snapshot()
            elif phase <= self.relay:  # in a fixed order: the fault verdicts depend on the ordinal
                out += [m for _, m in sorted(self._relay_out, key=lambda x: x[0])]
                self.relayed_frames += len(self._relay_out)
            self._relay_out = []
        return [(self.state_key(), out)]

    def _snapshot(self) -> list[Any]:
        """The epoch's shared data (tick t0), kept as sent: every member of a component computes
        the joint action from the same snapshots."""
        t0 = self.tick
        self.snaps = {t: v for t, v in self.snaps.items() if t >= t0}
        mask = sum(1 << (j - 1) for j in self.neighbours if self._up(j))
        last = self.last_scan.copy()
        self.snaps.setdefault(t0, {})[self.i] = Snapshot(set(self.mine), set(self.known), last,
                                                         set(range(0, self.c.n_cells, 48)), mask, self.cell,
                                                         self.period, self._records(t0))
        out = [mav.MAVLink_scan_set_message(t0, self.i, self.period, 0, bits(self.mine)),
               mav.MAVLink_scan_set_message(t0, self.i, self.period, 1, bits(self.known))]
        for first in range(0, self.c.n_cells, 48):
            ls = [0] * 48
            for k in range(48):
                cell = first + k
                if cell < self.c.n_cells and last[cell] > -math.inf:
                    ls[k] = int(round(last[cell] / self.sc.dt)) + 1
            out.append(mav.MAVLink_last_scan_message(t0, self.i, first, ls))
        out.append(mav.MAVLink_link_state_message(t0, self.i, mask, self.cell))
        return out + self._team_frame(t0)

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
        """A frame delivered from j (its own, or — snapshot frames — relayed from robot m.robot)."""
        if j not in self.team:
            return
        t = m.get_type()
        heard = self.team[j].heard
        self.team[j].heard = max(heard if heard is not None else -1, int(m.tick))
        seq = m.get_seq() if hasattr(m, "get_seq") else None
        if seq is not None:  # link state from the frames themselves: gaps in j's sequence numbers
            if j in self._seq:
                self.seq_gaps[j] += sequence_gaps([self._seq[j], int(seq)])
            self._seq[j] = int(seq)
            self.frames_in[j] += 1
        if t == "NEIGHBOUR_STATE":
            if math.isfinite(m.x) and math.isfinite(m.y):
                self._seen_at(j, (float(m.x), float(m.y)), int(m.tick))
            return
        if t not in SNAP_TYPES:
            return
        r = int(m.robot)
        if r == self.i or r not in self.team:
            return
        tick = int(m.tick)
        if tick == self.t0 and self.tick % self.ep < self.relay:  # pass it on in the next tick
            key = (r, tick, t, getattr(m, "which", getattr(m, "first_cell", 0)))
            if key not in self._relayed:
                self._relayed.add(key)
                self._relay_out.append((key, relay_copy(m)))
        if t == "SCAN_SET" and m.period > self.period:  # a teammate closed the period: so do we
            self.period = int(m.period)
            self.mine, self.known = set(), set()
            for other in self.team.values():
                other.own, other.known = None, None
        snap = self.snaps.setdefault(tick, {}).setdefault(r, Snapshot()) if tick >= self.t0 else None
        tm = self.team[r]
        fresh = tick >= tm.snap_tick
        if fresh:
            tm.snap_tick = tick
        if t == "SCAN_SET":
            cells = {c for c in cells_of(m.bits) if c < self.c.n_cells}
            if snap is not None:  # kept as sent, with its period (see _shared)
                snap.period = int(m.period)
                if m.which == 0:
                    snap.own = cells
                else:
                    snap.known = cells
            if m.period < self.period:
                return
            if m.which == 0:
                if fresh:
                    tm.own = cells
            elif fresh:
                tm.known = cells
        elif t == "LAST_SCAN":
            if tm.last_scan is None:
                tm.last_scan = np.full(self.c.n_cells, -math.inf)
            if snap is not None and snap.last is None:
                snap.last = np.full(self.c.n_cells, -math.inf)
            snap_last = snap.last if snap is not None else None
            for k, v in enumerate(m.scan_tick):
                cell = m.first_cell + k
                if v and cell < self.c.n_cells:
                    tm.last_scan[cell] = max(tm.last_scan[cell], (v - 1) * self.sc.dt)
                    if snap_last is not None:
                        snap_last[cell] = (v - 1) * self.sc.dt
            if snap is not None:
                snap.chunks.add(int(m.first_cell))
        elif t == "TEAM_CELLS":
            self._take_team(r, m, snap)
        elif t == "LINK_STATE":
            cell = int(m.cell) if m.cell < self.c.n_cells else None
            if cell is not None and r != j:
                self._note_cell(r, cell, tick, relayed=True)
            if snap is not None:
                snap.mask, snap.cell = int(m.up_mask), cell

    def _known_peer(self, j: int) -> bool:
        return j in self.team

    def _accept(self, j: int, m: Any) -> bool:
        """j's own frames; snapshot frames also relayed ones (the originator in ``robot``)."""
        if m.get_type() in SNAP_TYPES:
            return 1 <= getattr(m, "robot", 0) <= self.n
        return getattr(m, "robot", getattr(m, "index", j)) == j

    # ---- decisions
    def _knowledge(self) -> Knowledge:
        """i's knowledge at this epoch (``game.knowledge``): its own scans, and the teammates' scan
        sets and last-scan times as last shared (fresh from the robots it heard this tick: the
        shared scan sets of the cooperative game; last-known otherwise)."""
        kn = knowledge(self.i, self.mine, [tm.known for tm in self.team.values()],
                       [self.last_scan, *(tm.last_scan for tm in self.team.values())], self._positions())
        self.known |= kn.team
        return kn

    def _positions(self) -> dict[int, int]:
        """Robot -> cell as far as i knows: its own, and its live teammates' last-known cells (those
        whose record still counts, agents/igd/outside.py; "ignore": every one, of any age)."""
        positions = {self.i: self.cell}
        if self.outsiders == "ignore":
            positions.update({j: tm.cell for j, tm in self.team.items() if j not in self.dead})
        else:
            positions.update(counted(self._records(self.t0), self.sc.robots.absent_timeout_epochs))
        return positions

    def _view_of(self, j: int, kn: Knowledge) -> Knowledge:
        """Teammate j's knowledge as i reconstructs it (Alg. 7.1 step 4), by the rule j applies to
        itself (``game.knowledge``): j's own scans as j last shared them; the known sets of its
        teammates — j's own known set (what j had heard of them) and i's; the last-scan times of
        both; the positions as i knows them. Given the same data, j computes the same."""
        tm = self.team[j]
        return knowledge(j, tm.own or set(), [tm.known, self.known], [kn.last_scan, tm.last_scan], kn.positions)

    def _member_payoffs(self, t0: int, comp: list[int], free: dict[int, set[int]] | None = None,
                        outside: dict[int, int] | None = None) -> tuple[dict[int, list[float]], dict[int, int]]:
        """Every member's payoffs (7.23) at t0, rebuilt by the same formula from the same shared
        data — the members' complete t0 snapshots: r's own scan set for μ2, the union of the other
        members' known sets for μ3, the latest last-scan time over the members for μ4; μ1 = 0 on
        the cells kept free of r for the outsiders (``free[r]``), whose cells
        (``outside``) μ4's distance also reads. Scans of a period that a member has already closed
        no longer count. Returns the payoffs and the members' cells."""
        snaps = self.snaps[t0]
        top = max(snaps[r].period for r in comp)
        data = {r: ((part(snaps[r].own), snaps[r].known) if snaps[r].period == top else (set(), set()))
                for r in comp}
        last = np.maximum.reduce([part(snaps[r].last) for r in comp])
        positions = {r: int(part(snaps[r].cell)) for r in comp}
        seen = {**(outside or {}), **positions}
        now = t0 * self.sc.dt
        u = {}
        for r in comp:
            kr = knowledge(r, data[r][0], [data[q][1] for q in comp if q != r], [last], seen)
            u[r] = payoffs(self.c, kr, now, self.sc.robots.lam, self.w, self.sc.robots.mu4, (free or {}).get(r, ()))
        return u, positions

    def _component(self, t0: int) -> tuple[list[int], bool]:
        """The component of the t0 link masks (``game.closure``) and whether this robot holds the
        complete t0 snapshot of every member (then it knows the whole component)."""
        snaps = self.snaps.get(t0, {})
        masks = {r: s.mask for r, s in snaps.items() if s.mask is not None}
        comp = closure(self.i, masks, self.n, self.dead)
        ready = all(r == self.i or (r in snaps and snaps[r].complete(self.n_chunks, self.team_frames))
                    for r in comp)
        return comp, ready

    def _sweep_target(self) -> int:
        """The standard sweeping baseline: one line of 3 robots per block, boustrophedon over the
        block's columns, one column per epoch, no comms."""
        line = (self.i - 1) // 3
        row = (self.i - 1) % 3
        cols, period = self.sc.sweep_cols, self.sc.sweep_epochs
        e = self.tick // self.ep
        off = e % period
        off = off if off < cols else period - off
        return self.c.cell(row, line * cols + off)

    def _decide_epoch(self, t0: int, comp: list[int]) -> None:
        """One game epoch: the mode (cooperative with a component of two or more, Alg. 7.2 when
        alone with a teammate absent, non-cooperative alone) and the move; μ1 keeps the cells of
        the teammates outside the component free by the ``outsiders`` rule (agents/igd/records.py)."""
        sc = self.sc
        absent = [j for j in self.neighbours if j in self.dead or not link_up(  # never heard: from t = 0
            self.tick, self.team[j].heard if self.team[j].heard is not None else 0,
            sc.robots.absent_timeout_epochs * self.ep)]
        kn = self._knowledge()
        recs, outside = self._outsiders(t0, comp)
        if len(comp) > 1:
            self.mode = MODE_COOP
            cells = {r: int(part(self.snaps[t0][r].cell)) for r in comp}
            move = self._coop_move(t0, comp, {r: self._kept_free(recs, r, cells[r]) for r in comp}, outside)
        elif absent and self.cell != self.c.centre_cell():
            self.mode = MODE_ABSENT
            move = absent_move(self.c, self.cell, self._kept_free(recs, self.i, self.cell))
            self.last_payoffs = []
        else:
            self.mode = MODE_NONCOOP
            move = self._noncoop_move(t0, kn, self._kept_free(recs, self.i, self.cell))
        t = self.c.move_target(self.cell, move)
        self.target = t if t is not None else self.cell
        self.modes[MODE_NAMES[self.mode]] += 1
        self.mode_log.append((self.tick, MODE_NAMES[self.mode], tuple(comp)))

    def _coop_move(self, t0: int, comp: list[int], free: dict[int, set[int]], outside: dict[int, int]) -> int:
        """The cooperative game: the component's joint action from the members' t0 snapshots (the
        same at every member), its own part of it."""
        sc = self.sc
        u, positions = self._member_payoffs(t0, comp, free, outside)
        ja = joint_action(self.c, comp, u, positions, sc.robots.exhaustive_limit, self.prefer_high, free)
        self.joint_log[t0] = dict(ja)
        self._after_joint(t0, ja, positions)
        snaps = self.snaps[t0]
        if any(not part(snaps[r].mask) >> (q - 1) & 1 for r in comp for q in comp if q != r):
            self.multi_hop.add(t0)  # a member out of another's hearing: relayed data used
        self.last_payoffs = list(u[self.i])
        return ja[self.i]

    def _noncoop_move(self, t0: int, kn: Knowledge, free: set[int]) -> int:
        """The non-cooperative game: the best response to the teammates' predicted moves (Alg. 7.1
        step 4, eq. 4.24), the cells kept free for them too."""
        sc, now = self.sc, t0 * self.sc.dt
        views = {j: self._view_of(j, kn) for j in self.team if j not in self.dead and j in kn.positions}
        pred = predicted_targets(self.c, self.i, views, now, sc.robots.lam, self.w, sc.robots.mu4, self.prefer_high)
        move = noncoop_move(self.c, kn, pred, now, sc.robots.lam, self.w, sc.robots.mu4, self.prefer_high, free)
        self.last_payoffs = payoffs(self.c, kn, now, sc.robots.lam, self.w, sc.robots.mu4, set(pred.values()) | free)
        return move

    def _deploy_epoch(self, t0: int, comp: list[int], ready: bool) -> None:
        """One deployment epoch: wander until the whole (live) team is one component whose t0
        snapshots every member holds; there every member computes, from the same cells, the same
        slots and the same schedule — the line (eq. 7.17) after as many epochs as the farthest
        robot needs, one epoch to the diagonal formation (Prop. 7.1), then the game. No further
        agreement is needed (the lines of 2k blocks are out of each other's range)."""
        e = t0 // self.ep
        if self.phase == "wander":
            alive = [r for r in range(1, self.n + 1) if r not in self.dead]
            if ready and comp == alive:
                snaps = self.snaps[t0]
                cells = {r: int(part(snaps[r].cell)) for r in comp}
                line = self.c.line_formation(self.n)
                self.slots = assign_slots(self.c, cells, line)
                far = max(step_count(self.c, cells[r], line[self.slots[r]]) for r in comp)
                self.schedule = (e + far, e + far + 1)  # epochs: to the diagonal, to the game
                self.phase = "line"
        if self.phase != "wander":
            to_diag, to_game = self.schedule
            self.phase = "line" if e < to_diag else "diagonal" if e < to_game else "igd"
            if self.phase == "igd":
                self.deployed_at = self.tick
                self._decide_epoch(t0, comp)  # in formation: the game starts this epoch
                return
        self.deploy_log.append((t0, self.phase))
        if self.phase == "wander":
            move = wander_move(self.c, self.cell, self.sc.seed, self.i, e)
        else:
            goals = self.c.line_formation(self.n) if self.phase == "line" else self.c.formation(self.n)
            move = step_towards(self.c, self.cell, goals[self.slots[self.i]])
        t = self.c.move_target(self.cell, move)
        self.target = t if t is not None else self.cell
        self.mode = MODE_DEPLOY
        self.last_payoffs = []
        self.modes["deploy"] += 1
        self.mode_log.append((self.tick, "deploy", tuple(comp)))

    def decide(self) -> list[tuple[str, list[Any]]]:
        phase, t0 = self.tick % self.ep, self.t0
        decided = False
        if self.mode == MODE_SWEEP:
            if phase == 0:
                self.target = self._sweep_target()
                self.modes["sweep"] += 1
                decided = True
        elif self._decided != t0 and phase <= self.relay:
            comp, ready = self._component(t0)
            if ready or phase == self.relay:  # the whole component's data, or the round is over
                if not ready:  # play with the members whose snapshot came (all of the reachable
                    snaps = self.snaps.get(t0, {})  # ones, as flooding reaches them all)
                    comp = [r for r in comp if r == self.i or (r in snaps and snaps[r].complete(self.n_chunks,
                                                                                               self.team_frames))]
                    self.late_decisions += 1
                if self.phase != "igd":
                    self._deploy_epoch(t0, comp, ready)
                else:
                    self._decide_epoch(t0, comp)
                self._decided = t0
                decided = True
        if decided:
            self.epochs += 1
            if self.tel is not None:
                self.tel.set_tick(self.tick, self.sc.dt)
                self.tel.igd_agent(self.mode, self.last_payoffs, self.c.centre(self.target),
                                   {j: self.c.centre(tm.cell) for j, tm in self.team.items()})
        goal = self.c.centre(self.target)
        d = goal - np.asarray(self.xy)
        dist = float(np.hypot(*d))
        v = self.sc.robots.v
        hold = self.mode != MODE_SWEEP and phase < self.relay  # still until the round is over: the
        # links at exactly 2R (diagonal neighbours) carry the relay and break at the first move
        vel = (0.0, 0.0) if dist < 1e-12 or hold else tuple(d / dist * min(v, dist / self.sc.dt))
        cmd = mav.MAVLink_velocity_cmd_message(self.tick, float(vel[0]), float(vel[1]))
        return [(keys.cmd(self.run_id, self.name), [cmd])]

    def zero_command(self) -> list[Any]:
        """The "stop" command of the current tick: zero velocity."""
        return [mav.MAVLink_velocity_cmd_message(max(0, int(self.tick or 0)), 0.0, 0.0)]

    def result(self) -> dict[str, Any]:
        return {"node": self.name, "epochs": self.epochs, "modes": dict(self.modes),
                "mode_log": [list(x) for x in self.mode_log],
                "periods": self.period, "last_tick": self.tick,
                "deployed_at": self.deployed_at, "deploy_phases": {p: sum(1 for _, q in self.deploy_log if q == p)
                                                                 for p in ("wander", "line", "diagonal")},
                "relayed_frames": self.relayed_frames, "multi_hop_epochs": len(self.multi_hop),
                "late_decisions": self.late_decisions,
                "heard": {nodes.robot(j): tm.heard for j, tm in self.team.items()},
                "link_loss": {nodes.robot(j): round(self.seq_gaps[j] / max(1, self.seq_gaps[j] + self.frames_in[j]), 6)
                              for j in self.neighbours},
                "seq_gaps": {nodes.robot(j): self.seq_gaps[j] for j in self.neighbours}}


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.RobotNode] = IgdRobotNode
