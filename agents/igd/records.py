"""The IGD robot's records of its teammates' cells (agents/igd/outside.py): kept from their frames
and from the joint actions it computed, shared in the epoch's snapshot (TEAM_CELLS), merged in a
component, and what they give μ1 (cells kept free) and μ4 (other robots' positions). A mix-in of
:class:`agents.igd.robot.IgdRobotNode`; with ``robots.outsiders = "ignore"`` no TEAM_CELLS is sent
and outsiders are not used (a record is the latest direct frame, or relayed snapshot, of a teammate)."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.igd.frames import Snapshot, Teammate
from agents.igd.outside import age_of, counted, decode, encode, kept_free, merge_records
from comms.mavlink import mav
from picket.corridor import Corridor, heading_cell
from picket.scenarios.igd import IgdScenario, Outsiders

#: m: a teammate whose position changed by no more than this in a tick is at rest.
_AT_REST = 1e-9


class TeamRecords:
    """Needs ``sc``, ``c`` (the corridor), ``i``, ``ep`` (ticks per epoch), ``team``
    ({robot: Teammate}), ``dead``, ``cell``, ``tick``, ``outsiders`` (the rule) and ``snaps``."""

    sc: IgdScenario
    c: Corridor
    i: int
    ep: int
    team: dict[int, Teammate]
    dead: set[int]
    cell: int
    tick: int
    outsiders: Outsiders
    snaps: dict[int, dict[int, Snapshot]]  # t0 -> robot -> its snapshot of t0

    def _note_cell(self, j: int, cell: int, tick: int, relayed: bool = False) -> None:
        """Teammate j was on ``cell`` at ``tick``: its record, unless it has a younger one (rule
        "ignore": a direct frame always, a relayed one when its snapshot is the latest of j)."""
        tm = self.team[j]
        if self.outsiders == "ignore":
            if not relayed or tick >= tm.snap_tick:
                tm.cell = cell
        elif tm.cell_tick is None or tick >= tm.cell_tick:
            tm.cell, tm.cell_tick = cell, tick

    def _seen_at(self, j: int, xy: tuple[float, float], tick: int) -> None:
        """j's NEIGHBOUR_STATE of ``tick``: a record of the cell it is heading for
        (picket/corridor.py: heading_cell, from its position a tick before), which it reaches
        before the next epoch starts (rule "ignore": the cell it is in)."""
        tm = self.team[j]
        if self.outsiders == "ignore":
            self._note_cell(j, self.c.cell_of(np.asarray(xy)), tick)
            return
        prev = np.asarray(tm.seen[1] if tm.seen is not None and tm.seen[0] == tick - 1 else xy)
        tm.seen = (tick, xy)
        moving = float(np.hypot(*(np.asarray(xy) - prev))) > _AT_REST
        cell = heading_cell(self.c, prev, np.asarray(xy), _AT_REST)
        self._note_cell(j, cell, (tick // self.ep + 1) * self.ep if moving else tick)

    def _records(self, t0: int) -> dict[int, tuple[int, int]]:
        """{robot: (cell, age in epochs at t0)} of the live teammates it has heard of (directly, relayed,
        or as a member of a joint action it computed)."""
        return {j: (tm.cell, age_of(t0, tm.cell_tick, self.ep)) for j, tm in self.team.items()
                if j not in self.dead and tm.cell_tick is not None}

    def _team_frame(self, t0: int) -> list[Any]:
        """The snapshot's TEAM_CELLS frame (none under "ignore")."""
        if self.outsiders == "ignore":
            return []
        cells, ages = encode(self._records(t0))
        return [mav.MAVLink_team_cells_message(t0, self.i, cells, ages)]

    def _take_team(self, r: int, m: Any, snap: Snapshot | None) -> None:
        """Robot r's TEAM_CELLS of tick m.tick: kept in r's snapshot as sent, and a record of r's
        that is younger than this robot's own becomes its own (ages are in whole epochs: the record
        is taken to hold from the start of its epoch)."""
        recs = decode(m.cell, m.age, self.c.n_cells)
        if snap is not None:
            snap.team = recs
        e = int(m.tick) // self.ep
        for j, (cell, age) in recs.items():
            if j != self.i and j in self.team and j not in self.dead:
                self._note_cell(j, cell, (e - age) * self.ep)

    def _after_joint(self, t0: int, moves: dict[int, int], positions: dict[int, int]) -> None:
        """The joint action just computed: each member's target is where it stands at the next
        epoch's start (a record of age 0 then)."""
        if self.outsiders == "ignore":
            return
        for r, m in moves.items():
            t = self.c.move_target(positions[r], m)
            if r != self.i and r in self.team and t is not None:
                self._note_cell(r, t, t0 + self.ep)

    def _outside_records(self, t0: int, comp: list[int]) -> dict[int, tuple[int, int]]:
        """{robot: (cell, age)} of the teammates outside ``comp`` for a decision at t0: the members'
        shared records merged (cooperative: every member the same), or this robot's own (alone)."""
        if self.outsiders == "ignore":
            return {}
        if len(comp) > 1:
            snaps = self.snaps[t0]
            return merge_records({r: snaps[r].team or {} for r in comp}, exclude=comp)
        return {j: rec for j, rec in self._records(t0).items() if j != self.i}

    def _kept_free(self, recs: dict[int, tuple[int, int]], r: int, cell: int) -> set[int]:
        """The cells μ1 sets to 0 for robot r on ``cell`` because of the outsiders ``recs`` (never
        its own cell: staying put is always allowed)."""
        return kept_free(self.c, recs, self.outsiders, self.sc.robots.absent_timeout_epochs, r) - {cell}

    def _outsiders(self, t0: int, comp: list[int]) -> tuple[dict[int, tuple[int, int]], dict[int, int]]:
        """The outsiders' records (:meth:`_outside_records`) and {robot: cell} of those that still
        count, for μ4's distance."""
        recs = self._outside_records(t0, comp)
        return recs, counted(recs, self.sc.robots.absent_timeout_epochs)
