"""Deployment of the IGD team (thesis 7.1.1 and 7.3.1, eq. 7.17, Prop. 7.1; ``igd.md``), as pure
functions of the corridor, the cells and the seed.

After a Poisson drop the robots *wander* (one seeded random king move per epoch) until the whole
team is one connected component; then they form a *line* perpendicular to ∂L1 (eq. 7.17: in each
block its middle column), each robot taking the slot that the same assignment — computed by every
member from the same shared cells — gives it; then they step to the *diagonal formation* of
Prop. 7.1 (slot s: one cell away), and the game starts. The schedule (epochs to the line: the
farthest robot's king moves; one more to the diagonal) is computed with the assignment, so the
later phases need no connectivity (for k >= 1 the blocks' lines are 3a > 2R apart). Cells and moves
as in picket/corridor.py.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from agents.igd.game import hungarian
from picket import rng
from picket.corridor import MOVES, STAY, Corridor


def wander_move(corridor: Corridor, here: int, seed: int, robot: int, epoch: int) -> int:
    """A random feasible king move (not "stay"), a pure function of (seed, robot, epoch)."""
    feasible = [m for m in range(len(MOVES)) if m != STAY and corridor.move_target(here, m) is not None]
    u = rng.uniform(seed, "igd.wander", robot, epoch)
    return feasible[min(len(feasible) - 1, int(u * len(feasible)))]


def step_count(corridor: Corridor, a: int, b: int) -> int:
    """King moves from cell a to cell b (the Chebyshev distance in cells)."""
    (ra, ca), (rb, cb) = corridor.rc(a), corridor.rc(b)
    return max(abs(ra - rb), abs(ca - cb))


def assign_slots(corridor: Corridor, cells: Mapping[int, int], slots: list[int]) -> dict[int, int]:
    """Robot id -> slot index: the assignment of the robots (at ``cells``) to the slot cells with
    the fewest king moves in total (Hungarian). Ties go to lower ids on lower slots, so every
    member computes the same from the same cells, whatever order it lists them in."""
    ids = sorted(cells)
    n, m = len(ids), len(slots)
    cost = np.array([[step_count(corridor, cells[r], slots[s]) + 1e-6 * ((a * m + s) / (n * m))
                      for s in range(m)] for a, r in enumerate(ids)])
    cols = hungarian(cost)
    return {r: int(cols[a]) for a, r in enumerate(ids)}


def step_towards(corridor: Corridor, here: int, goal: int) -> int:
    """The king move one cell nearer ``goal`` (fewest remaining moves, then the shortest
    Euclidean distance, then the lower move index); "stay" there."""
    if here == goal:
        return STAY
    g = corridor.centre(goal)
    best, arg = (1 << 30, np.inf), STAY
    for mv in range(len(MOVES)):
        e = corridor.move_target(here, mv)
        if e is None:
            continue
        key = (step_count(corridor, e, goal), float(np.hypot(*(corridor.centre(e) - g))))
        if key < best:
            best, arg = key, mv
    return arg
