"""What an IGD robot keeps of its teammates and of one epoch's snapshots, and the frame helpers of
the consensus round (agents/igd/robot.py): bit fields of cell sets, a relayed copy of a frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from comms.mavlink import mav

T = TypeVar("T")

#: The frames of an epoch's snapshot (the relayed ones keep the originator in ``robot``).
SNAP_TYPES = ("SCAN_SET", "LAST_SCAN", "LINK_STATE", "TEAM_CELLS")


def bits(cells: set[int]) -> list[int]:
    """SCAN_SET's 64-byte bit field of a set of cells (bit c: cell c)."""
    out = [0] * 64
    for c in cells:
        out[c // 8] |= 1 << (c % 8)
    return out


def cells_of(b: Any) -> set[int]:
    """The set of cells of a SCAN_SET bit field."""
    return {8 * k + i for k, v in enumerate(b) for i in range(8) if v >> i & 1}


def relay_copy(m: Any) -> Any:
    """A new frame with the same payload (the relayer's own header and sequence number)."""
    t = m.get_type()
    if t == "SCAN_SET":
        return mav.MAVLink_scan_set_message(m.tick, m.robot, m.period, m.which, list(m.bits))
    if t == "LAST_SCAN":
        return mav.MAVLink_last_scan_message(m.tick, m.robot, m.first_cell, list(m.scan_tick))
    if t == "TEAM_CELLS":
        return mav.MAVLink_team_cells_message(m.tick, m.robot, list(m.cell), list(m.age))
    return mav.MAVLink_link_state_message(m.tick, m.robot, m.up_mask, m.cell)


@dataclass
class Teammate:
    cell: int  # its last-known cell (its start cell until heard of)
    heard: int | None = None  # last tick a frame was delivered from it (direct link only)
    own: set[int] | None = None  # its latest shared data (direct or relayed), of tick snap_tick
    known: set[int] | None = None
    last_scan: np.ndarray | None = None
    snap_tick: int = -1
    cell_tick: int | None = None  # when ``cell`` holds, as a record (agents/igd/outside.py); None: no record
    seen: tuple[int, tuple[float, float]] | None = None  # (tick, position) of its last NEIGHBOUR_STATE


def part(v: T | None) -> T:
    """A part of a snapshot that every complete one (:meth:`Snapshot.complete`) has: never None."""
    assert v is not None, "a part of an incomplete snapshot"
    return v


@dataclass
class Snapshot:
    """One robot's shared data of one epoch start, as received (parts may be lost)."""

    own: set[int] | None = None
    known: set[int] | None = None
    last: np.ndarray | None = None
    chunks: set[int] = field(default_factory=set)  # LAST_SCAN first_cell values received
    mask: int | None = None
    cell: int | None = None
    period: int = -1
    team: dict[int, tuple[int, int]] | None = None  # TEAM_CELLS: robot -> (cell, age in epochs)

    def complete(self, n_chunks: int, team: bool = False) -> bool:
        """Every part received (``team``: TEAM_CELLS too, sent unless outsiders = "ignore")."""
        return (self.own is not None and self.known is not None and self.mask is not None
                and self.cell is not None and len(self.chunks) == n_chunks
                and (not team or self.team is not None))
