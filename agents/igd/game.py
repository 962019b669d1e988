"""The IGD game (thesis Ch. 7, Algorithm 7.1, eq. 7.23; ``shared/spec/igd.md``) as pure functions.

A robot's strategy set at a decision epoch is the 8 king moves to a neighbouring cell plus "stay"
(moves off the corridor are infeasible). For a candidate target cell E, robot i's payoff is

    u_i(E) = μ1·w1·(μ2·w2 + μ3·w3 + μ4·w4)                                   (7.23)

with μ1 = 1 if E is feasible and not the target of a teammate (as far as i knows), μ2 = 1 if i has
not scanned E in the current monitoring period, μ3 = 1 if no teammate has (as far as i knows),
and μ4 the intrusion probability of E: ``"age"`` (default) 1 − exp(−λ·area(E)·age(E)), age being the
time since E was last scanned by anyone as far as i knows; ``"distance"`` the literal eq. 7.16,
1 − exp(−λ·(d − R)·2R) with d the distance from E to the nearest other robot.

Cooperative game: the robots of one connected component maximise the sum of payoffs with no two
robots on one cell (Pareto-optimal, Def. 7.1). The payoff of a robot depends only on its own target
given the shared data, so the joint problem is an assignment problem; it is solved exhaustively up
to ``exhaustive_limit`` robots and by the Hungarian method above. Both use the same deterministic
tie-break (a tiny perturbation that prefers lower move indices, lower ids first), so every member
computes the same joint action from the same data, whatever order it lists the members in.

Non-cooperative game: robot i predicts each teammate's best move from its last data (Alg. 7.1,
step 4) and plays its best response (eq. 4.24): the best payoff with μ1 = 0 on predicted targets.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from picket.corridor import MOVES, STAY, Corridor

#: Tie-break perturbation: far below any payoff difference (payoffs differ by >= ~1e-6 unless equal).
_TIE = 1e-9


@dataclass(frozen=True)
class Weights:
    """w1 in (0, 1), w2 = w3 << w4 (the thesis); the spec's defaults."""

    w1: float = 0.5
    w2: float = 1.0
    w3: float = 1.0
    w4: float = 10.0


@dataclass
class Knowledge:
    """What one robot knows at an epoch. Times in s.

    me: its own id; mine: cells it scanned this period; team: cells teammates scanned this period
    (as far as it knows); last_scan: (n_cells,) time each cell was last scanned by anyone, as far
    as it knows (−inf: never); positions: last known cell of every robot it knows (itself included).
    """

    me: int
    mine: set[int] = field(default_factory=set)
    team: set[int] = field(default_factory=set)
    last_scan: np.ndarray = field(default_factory=lambda: np.zeros(0))
    positions: dict[int, int] = field(default_factory=dict)


def knowledge(me: int, own: Iterable[int], others_known: Iterable[Iterable[int] | None],
              lasts: Iterable[np.ndarray | None], positions: Mapping[int, int]) -> Knowledge:
    """Robot ``me``'s knowledge for eq. 7.23, built by this one rule wherever it is built: by a robot
    for itself, by every member of a component for each member (the cooperative game), and by a
    robot predicting a teammate (the non-cooperative game, Alg. 7.1 step 4).

    ``own``: the cells ``me`` scanned this period (μ2 = 0 there). ``others_known``: the known sets
    of its teammates (cells they scanned or heard of this period; None: none shared); μ3 = 0 on
    their union less ``own`` — a known set cannot tell a teammate's own scan from news of me's, so
    a cell me scanned counts once, in μ2 (in μ3 instead it would pay the same when w2 = w3).
    ``lasts``: (n_cells,) last-scan times (s, −inf never; None skipped), merged by their maximum
    for μ4; at least one. ``positions``: robot -> cell, as far as me knows."""
    own = set(own)
    team: set[int] = set()
    for k in others_known:
        team |= set(k or ())
    arrays = [np.asarray(x, float) for x in lasts if x is not None]
    return Knowledge(me=me, mine=own, team=team - own, last_scan=np.maximum.reduce(arrays),
                     positions=dict(positions))


def mu4_age(lam: float, area: float, age: float) -> float:
    """μ4 in the Poisson form of eq. 7.14–7.16 with the age reading: 1 − exp(−λ·area·age)."""
    if age == math.inf:
        return 1.0
    return 1.0 - math.exp(-lam * area * max(0.0, age))


def mu4_distance(lam: float, d: float, R: float) -> float:
    """The literal eq. 7.16: 1 − exp(−λ·(d − R)·2R), d the distance to the nearest other robot."""
    return 1.0 - math.exp(-lam * max(0.0, d - R) * 2.0 * R)


def payoffs(corridor: Corridor, kn: Knowledge, now: float, lam: float, w: Weights = Weights(),
            mu4: Literal["age", "distance"] = "age", blocked: Iterable[int] = ()) -> list[float]:
    """u_i(E) of eq. 7.23 for each of the 9 moves of robot ``kn.me`` (index into MOVES).

    ``blocked``: cells μ1 sets to 0 (targets of teammates, as far as i knows). An infeasible move
    has payoff 0 (μ1 = 0)."""
    here = kn.positions[kn.me]
    blocked = set(blocked)
    area = corridor.a ** 2
    others = [c for r, c in kn.positions.items() if r != kn.me]
    out = []
    for m in range(len(MOVES)):
        e = corridor.move_target(here, m)
        if e is None or e in blocked:
            out.append(0.0)
            continue
        mu2 = 0.0 if e in kn.mine else 1.0
        mu3 = 0.0 if e in kn.team else 1.0
        if mu4 == "age":
            last = kn.last_scan[e] if len(kn.last_scan) else -math.inf
            m4 = mu4_age(lam, area, now - last if last > -math.inf else math.inf)
        else:
            if others:
                ce = corridor.centre(e)
                d = min(float(np.hypot(*(ce - corridor.centre(o)))) for o in others)
            else:
                d = math.inf
            m4 = 1.0 if d == math.inf else mu4_distance(lam, d, corridor.R)
        out.append(w.w1 * (mu2 * w.w2 + mu3 * w.w3 + m4 * w.w4))
    return out


def _perturbed(u: Sequence[float], rank: int, n: int, prefer_high: bool = False) -> list[float]:
    """Deterministic tie-break: prefer lower move indices (``prefer_high``: higher), more strongly
    for lower-ranked robots."""
    scale = _TIE * (n - rank)
    last = len(u) - 1
    return [x - scale * ((last - m) if prefer_high else m) / len(u) for m, x in enumerate(u)]


def best_response(u: Sequence[float], prefer_high: bool = False) -> int:
    """The move with the highest payoff (eq. 4.24); ties: the lowest move index (``prefer_high``:
    the highest)."""
    best, arg = -math.inf, STAY
    for m in (range(len(u) - 1, -1, -1) if prefer_high else range(len(u))):
        if u[m] > best + 1e-15:
            best, arg = u[m], m
    return arg


def joint_action(corridor: Corridor, members: Sequence[int], u: Mapping[int, Sequence[float]],
                 positions: Mapping[int, int], exhaustive_limit: int = 4,
                 prefer_high: bool = False, blocked: Mapping[int, Iterable[int]] | None = None) -> dict[int, int]:
    """The cooperative game's joint action: member -> move, maximising Σ u_i with distinct target
    cells (infeasible moves excluded). A member's move onto ``blocked[member]`` — a cell kept free
    for the teammates outside the component, other than its own — costs more than any sum of
    payoffs can gain: the joint action has as few of them as distinct targets allow (none unless
    members already share a cell). Deterministic and independent of the order of
    ``members``; ties go to lower move indices (``prefer_high``: higher)."""
    ids = sorted(members)
    n = len(ids)
    pu = {r: _perturbed(u[r], k, n, prefer_high) for k, r in enumerate(ids)}
    cost = 1.0 + sum(max(abs(x) for x in u[r]) for r in ids)  # > the spread of any sum of payoffs
    for r in ids:
        bl = set((blocked or {}).get(r, ())) - {positions[r]}
        pu[r] = [x - cost if corridor.move_target(positions[r], m) in bl else x for m, x in enumerate(pu[r])]
    options = {r: [m for m in range(len(MOVES)) if corridor.move_target(positions[r], m) is not None]
               for r in ids}
    if n <= exhaustive_limit:
        return _exhaustive(corridor, ids, pu, positions, options)
    return _assignment(corridor, ids, pu, positions, options)


def _exhaustive(corridor: Corridor, ids: list[int], pu: Mapping[int, list[float]],
                positions: Mapping[int, int], options: Mapping[int, list[int]]) -> dict[int, int]:
    """The best joint move by depth-first search over ``itertools.product(*options)`` order: the
    first combination of distinct targets with the highest Σ pu (summed in ``ids`` order, so the
    floats are those of a plain ``sum``). A prefix is cut when it clashes, or when even the best
    remaining payoffs cannot beat the best sum so far (by more than a float margin far below the
    tie-break): the answer is the one of a full enumeration, found in a fraction of it."""
    n = len(ids)
    cand = [[(m, corridor.move_target(positions[r], m), pu[r][m]) for m in options[r]] for r in ids]
    rest = [0.0] * (n + 1)  # rest[i]: the sum of the best payoffs of robots i.. (an upper bound)
    for i in range(n - 1, -1, -1):
        rest[i] = rest[i + 1] + max(x for _, _, x in cand[i])
    best, arg = -math.inf, None
    combo = [0] * n
    used: set[Any] = set()

    def dfs(i: int, s: float) -> None:
        nonlocal best, arg
        if i == n:
            if s > best:
                best, arg = s, tuple(combo)
            return
        if s + rest[i] < best - 1e-12:
            return
        for m, t, x in cand[i]:
            if t in used:
                continue
            used.add(t)
            combo[i] = m
            dfs(i + 1, s + x)
            used.discard(t)

    dfs(0, 0)
    assert arg is not None
    return dict(zip(ids, arg))


def _assignment(corridor: Corridor, ids: list[int], pu: Mapping[int, list[float]],
                positions: Mapping[int, int], options: Mapping[int, list[int]]) -> dict[int, int]:
    """Robots to target cells as a rectangular assignment problem (Hungarian method, O(n²·m))."""
    cells = sorted({t for r in ids for m in options[r]  # options: the moves that stay on the corridor
                    if (t := corridor.move_target(positions[r], m)) is not None})
    col = {c: j for j, c in enumerate(cells)}
    big = 1e9
    cost = np.full((len(ids), len(cells)), big)
    move_of: dict[tuple[int, int], int] = {}
    for i, r in enumerate(ids):
        for m in options[r]:
            t = corridor.move_target(positions[r], m)
            assert t is not None  # options: the moves that stay on the corridor
            j = col[t]
            cost[i, j] = -pu[r][m]
            move_of[(i, j)] = m
    assign = hungarian(cost)
    return {ids[i]: move_of[(i, j)] for i, j in enumerate(assign)}


def hungarian(cost: np.ndarray) -> list[int]:
    """Minimum-cost assignment of every row to a distinct column (rows <= columns).
    Returns the column of each row. The classic O(n²·m) potentials method."""
    n, m = cost.shape
    INF = math.inf
    u = [0.0] * (n + 1)
    v = [0.0] * (m + 1)
    p = [0] * (m + 1)
    way = [0] * (m + 1)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = [INF] * (m + 1)
        used = [False] * (m + 1)
        while True:
            used[j0] = True
            i0, delta, j1 = p[j0], INF, 0
            for j in range(1, m + 1):
                if not used[j]:
                    cur = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j], way[j] = cur, j0
                    if minv[j] < delta:
                        delta, j1 = minv[j], j
            for j in range(m + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    out = [0] * n
    for j in range(1, m + 1):
        if p[j]:
            out[p[j] - 1] = j - 1
    return out


def predicted_targets(corridor: Corridor, me: int, views: Mapping[int, Knowledge], now: float,
                      lam: float, w: Weights = Weights(), mu4: Literal["age", "distance"] = "age",
                      prefer_high: bool = False) -> dict[int, int]:
    """Alg. 7.1 step 4: each teammate's predicted best target cell, from the last data of it
    (``views[j]``: robot me's reconstruction of j's knowledge)."""
    out = {}
    for j, kn in views.items():
        if j == me:
            continue
        m = best_response(payoffs(corridor, kn, now, lam, w, mu4), prefer_high)
        t = corridor.move_target(kn.positions[j], m)
        out[j] = t if t is not None else kn.positions[j]
    return out


def noncoop_move(corridor: Corridor, kn: Knowledge, predicted: Mapping[int, int], now: float,
                 lam: float, w: Weights = Weights(), mu4: Literal["age", "distance"] = "age",
                 prefer_high: bool = False, also: Iterable[int] = ()) -> int:
    """The non-cooperative game: the best response to the teammates' predicted targets (eq. 4.24),
    μ1 = 0 on those and on the cells ``also`` blocks (kept free for teammates, as far as i knows)."""
    blocked = {c for r, c in predicted.items() if r != kn.me} | set(also)
    return best_response(payoffs(corridor, kn, now, lam, w, mu4, blocked), prefer_high)


def components(ids: Iterable[int], up: Iterable[tuple[int, int]]) -> list[list[int]]:
    """Connected components of the up-link graph (undirected), each sorted, sorted by first id."""
    ids = sorted(set(ids))
    parent = {i: i for i in ids}

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in up:
        if a in parent and b in parent:
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for i in ids:
        groups.setdefault(find(i), []).append(i)
    return sorted(groups.values())


def closure(me: int, masks: Mapping[int, int], n: int, dead: Iterable[int] = ()) -> list[int]:
    """The connected component of ``me`` in the up-link graph that the link masks of one epoch
    describe (``masks[r]``: bit q−1 set when r hears q; undirected), without the dead robots.

    A member that holds the masks of every robot of its closure knows the whole component: any
    neighbour of a member would be in that member's mask."""
    dead = set(dead)
    edges = [(r, q) for r, m in masks.items() if r not in dead
             for q in range(1, n + 1) if q != r and q not in dead and m >> (q - 1) & 1]
    for comp in components([r for r in range(1, n + 1) if r not in dead or r == me], edges):
        if me in comp:
            return comp
    return [me]


def link_up(now_tick: int, last_heard_tick: int | None, timeout_ticks: int) -> bool:
    """A link is up for robot i when it heard from j within the last ``timeout_ticks`` ticks."""
    return last_heard_tick is not None and now_tick - last_heard_tick <= timeout_ticks


def sequence_gaps(seqs: Sequence[int]) -> int:
    """Frames missing from a run of 8-bit MAVLink sequence numbers (one stream)."""
    return sum((b - a - 1) % 256 for a, b in zip(seqs, seqs[1:]))


def absent_move(corridor: Corridor, here: int, blocked: Iterable[int] = ()) -> int:
    """Alg. 7.2: a robot with no teammate in range heads for the centre of the area: the king move
    that reduces the distance to the centre cell most (stay when there), never onto a ``blocked``
    cell (kept free for a teammate, as far as it knows; stay when every nearer cell is)."""
    blocked = set(blocked) - {here}
    target = corridor.centre(corridor.centre_cell())
    best, arg = float(np.hypot(*(corridor.centre(here) - target))), STAY
    for m in range(len(MOVES) - 1):
        e = corridor.move_target(here, m)
        if e is None or e in blocked:
            continue
        d = float(np.hypot(*(corridor.centre(e) - target)))
        if d < best - 1e-12:
            best, arg = d, m
    return arg
