"""Teammates outside a robot's component (igd.md) as pure functions.

A robot knows where each teammate last was even when the link is down: a *record* (cell, age) —
the cell, and the number of decision epochs since it held (0: at this epoch's start). Records come
from the teammate's own frames (NEIGHBOUR_STATE every tick, LINK_STATE in the snapshot) and from
the joint action of the last cooperative epoch (every member's target is where it stands at the
next epoch's start). The members of a component share their records in the epoch's snapshot
(TEAM_CELLS) and all merge them by :func:`merge_records`, so they still compute the same joint
action; a robot playing alone uses its own.

The spec's μ1 ("not the target of a teammate, as far as i knows") and μ4's distance ("the nearest
other robot") then cover the teammates outside the component, by the scenario's rule
``robots.outsiders``. As far as i knows, an outsider may move to any cell of its *reach* — its
cell and the king moves from it — and nobody tells i which:

- ``"yield"`` (default): of two robots that do not play together, the one with the higher id
  yields: robot i keeps free (μ1 = 0) the reach of every outsider with a lower id, and the cell of
  every outsider with a higher id. So the pair never meet on one cell while their records hold,
  and the one with the lower id still moves on (two lone robots heading for the centre, Alg. 7.2,
  meet there instead of piling onto it, or keeping each other off it for ever);
- ``"reach"``: i keeps free the reach of every outsider (both of a pair give way);
- ``"cell"``: the cell of every outsider (it is taken to stay);
- ``"ignore"``: outsiders are not there.

How age enters: a record counts while it is younger than ``absent_timeout_epochs`` — the clock
after which a silent teammate is absent (Alg. 7.2): its cells then keep their high μ4 and nobody
keeps off them — and it counts as the teammate standing on its cell (a record of age A may be up to
A cells out; ages are compared only to pick the youngest record). μ4's distance form reads every
record that counts as a robot on its cell.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from picket.corridor import MOVES, Corridor
from picket.scenarios.igd import Outsiders

#: TEAM_CELLS: no record of that robot (cell, age).
NO_CELL, NO_AGE = 65535, 255


def age_of(t0: int, cell_tick: int, epoch_ticks: int) -> int:
    """Epochs between a record valid at tick ``cell_tick`` and the epoch starting at tick ``t0``
    (0: valid at t0 or later), capped at NO_AGE − 1."""
    return min(NO_AGE - 1, max(0, t0 // epoch_ticks - cell_tick // epoch_ticks))


def merge_records(reports: Mapping[int, Mapping[int, tuple[int, int]]],
                  exclude: Iterable[int] = ()) -> dict[int, tuple[int, int]]:
    """The component's records: ``reports[r]`` is reporter r's {robot: (cell, age)}; for every robot
    not in ``exclude``, the youngest record over the reporters, a tie to the lowest reporter id.
    The same for every member that holds the same reports, whatever their order."""
    exclude = set(exclude)
    best: dict[int, tuple[int, int, int]] = {}  # robot -> (age, reporter, cell)
    for r in sorted(reports):
        for j, (cell, age) in reports[r].items():
            if j in exclude or age >= NO_AGE or cell == NO_CELL:
                continue
            if j not in best or (age, r) < best[j][:2]:
                best[j] = (age, r, cell)
    return {j: (cell, age) for j, (age, _, cell) in sorted(best.items())}


def counted(records: Mapping[int, tuple[int, int]], absent_epochs: int) -> dict[int, int]:
    """robot -> cell for the records that still count (younger than ``absent_epochs``)."""
    return {j: cell for j, (cell, age) in records.items() if age < absent_epochs}


def kept_free(corridor: Corridor, records: Mapping[int, tuple[int, int]], rule: Outsiders,
              absent_epochs: int, me: int) -> set[int]:
    """The cells μ1 sets to 0 for robot ``me`` because of the outsiders of ``records`` ({robot:
    (cell, age)}) under ``rule`` (module docstring); records ``absent_epochs`` old or older do not
    count."""
    out: set[int] = set()
    if rule == "ignore":
        return out
    for j, cell in counted(records, absent_epochs).items():
        if rule == "reach" or (rule == "yield" and j < me):
            out |= {t for m in range(len(MOVES)) if (t := corridor.move_target(cell, m)) is not None}
        else:
            out.add(cell)
    return out


def encode(records: Mapping[int, tuple[int, int]], n: int = 64) -> tuple[list[int], list[int]]:
    """TEAM_CELLS arrays (cell, age) of robots 1..n from {robot: (cell, age)}."""
    cells, ages = [NO_CELL] * n, [NO_AGE] * n
    for j, (cell, age) in records.items():
        if 1 <= j <= n:
            cells[j - 1], ages[j - 1] = int(cell), min(NO_AGE, int(age))
    return cells, ages


def decode(cells: Iterable[int], ages: Iterable[int], n_cells: int) -> dict[int, tuple[int, int]]:
    """{robot: (cell, age)} from TEAM_CELLS arrays; entries without a record or off the corridor dropped."""
    return {k + 1: (int(c), int(a)) for k, (c, a) in enumerate(zip(cells, ages))
            if a < NO_AGE and c < n_cells}
