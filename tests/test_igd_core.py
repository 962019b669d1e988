"""IGD's pure core (issue #4, in progress): corridor geometry, payoff (7.23), the cooperative
joint action (checked against brute force), the non-cooperative best response, link state."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from agents.igd.game import (Knowledge, Weights, absent_move, best_response, closure, components, hungarian,
                             joint_action, link_up, mu4_age, mu4_distance, noncoop_move, payoffs,
                             sequence_gaps)
from picket.corridor import MOVES, STAY, Corridor, least_risk_cell, least_risk_entry


def test_corridor_geometry_assumption_7_1():
    c0, c1 = Corridor(1.0, 0), Corridor(1.0, 1)
    assert c0.a == pytest.approx(math.sqrt(2))
    assert (c0.rows, c0.cols, c0.n_cells) == (3, 3, 9) and (c1.rows, c1.cols) == (3, 6)
    assert c0.default_robots() == 3 and c1.default_robots() == 6 and Corridor(1.0, 2).cols == 12
    assert np.allclose(c0.centre(4), [1.5 * c0.a, 1.5 * c0.a])
    # a robot at a cell centre senses the whole cell: the corner is exactly R away
    assert float(np.hypot(*(c0.centre(0) - [0.0, 0.0]))) == pytest.approx(1.0)
    assert c0.move_target(0, 4) is None and c0.move_target(0, 1) == 4 and c0.move_target(4, STAY) == 4
    assert c0.diagonal_formation() == [0, 4, 8] and c1.diagonal_formation() == [0, 7, 14, 3, 10, 17]
    assert c0.cell_of(np.array([2.0, 0.1])) == 1


def test_payoff_eq_7_23_exact():
    c = Corridor(1.0, 0)
    kn = Knowledge(me=1, mine={1}, team={3}, last_scan=np.full(9, -math.inf), positions={1: 4, 2: 8})
    kn.last_scan[5] = 6.0  # cell 5 scanned 4 s ago
    u = payoffs(c, kn, now=10.0, lam=0.5)
    w = Weights()
    area = c.a ** 2  # 2 m²
    assert u[0] == pytest.approx(w.w1 * (w.w2 + w.w3 + w.w4 * (1 - math.exp(-0.5 * area * 4.0))))  # E: cell 5
    assert u[STAY] == pytest.approx(w.w1 * (w.w2 + w.w3 + w.w4))  # cell 4, never scanned
    assert u[6] == pytest.approx(w.w1 * (0 + w.w3 + w.w4))  # S: cell 1, scanned by me
    assert u[5] == pytest.approx(w.w1 * (w.w2 + w.w3 + w.w4))  # SW: cell 0
    assert payoffs(c, kn, 10.0, 0.5, blocked={5})[0] == 0.0  # μ1 = 0 on a teammate's target
    assert mu4_age(0.5, 2.0, 0.0) == 0.0 and mu4_age(0.5, 2.0, math.inf) == 1.0
    assert mu4_distance(0.5, 3.0, 1.0) == pytest.approx(1 - math.exp(-0.5 * 2.0 * 2.0))


def _brute(c, ids, u, pos):
    best = -math.inf
    for combo in itertools.product(range(len(MOVES)), repeat=len(ids)):
        t = [c.move_target(pos[r], m) for r, m in zip(ids, combo)]
        if None in t or len(set(t)) < len(t):
            continue
        best = max(best, sum(u[r][m] for r, m in zip(ids, combo)))
    return best


def _value(c, ja, u, pos):
    t = [c.move_target(pos[r], m) for r, m in ja.items()]
    assert None not in t and len(set(t)) == len(t)
    return sum(u[r][m] for r, m in ja.items())


@settings(max_examples=60, deadline=None)
@given(data=st.data(), n=st.integers(1, 4), k=st.integers(0, 1))
def test_cooperative_optimum_is_the_brute_force_maximum(data, n, k):
    c = Corridor(1.0, k)
    cells = data.draw(st.lists(st.integers(0, c.n_cells - 1), min_size=n, max_size=n, unique=True))
    ids = list(range(1, n + 1))
    pos = dict(zip(ids, cells))
    u = {}
    for r in ids:  # payoffs from a random shared scan state, as each member computes them
        kn = Knowledge(me=r, mine=set(data.draw(st.sets(st.integers(0, c.n_cells - 1), max_size=4))),
                       team=set(data.draw(st.sets(st.integers(0, c.n_cells - 1), max_size=4))),
                       last_scan=np.asarray(data.draw(st.lists(st.floats(-20.0, 0.0), min_size=c.n_cells,
                                                               max_size=c.n_cells))), positions=pos)
        u[r] = payoffs(c, kn, 0.0, 0.5)
    ja = joint_action(c, ids, u, pos)
    assert _value(c, ja, u, pos) == pytest.approx(_brute(c, ids, u, pos), abs=1e-6)
    # every member computes the same joint action, whatever order it lists the component in
    assert joint_action(c, list(reversed(ids)), u, pos) == ja


def _first_best(c, ids, pu, pos):
    """The reference: every combination in itertools.product order, the first with the best sum."""
    opts = [[m for m in range(len(MOVES)) if c.move_target(pos[r], m) is not None] for r in ids]
    best, arg = -math.inf, None
    for combo in itertools.product(*opts):
        t = [c.move_target(pos[r], m) for r, m in zip(ids, combo)]
        if len(set(t)) < len(t):
            continue
        s = sum(pu[r][m] for r, m in zip(ids, combo))
        if s > best:
            best, arg = s, combo
    return dict(zip(ids, arg))


@settings(max_examples=80, deadline=None)
@given(data=st.data(), n=st.integers(1, 4), k=st.integers(0, 1))
def test_pruned_search_returns_exactly_the_full_enumerations_first_optimum(data, n, k):
    """The depth-first search with its bound is an optimisation only: the same joint action as the
    plain enumeration, ties included (payoffs from a few values, so ties are common)."""
    from agents.igd.game import _exhaustive

    c = Corridor(1.0, k)
    cells = data.draw(st.lists(st.integers(0, c.n_cells - 1), min_size=n, max_size=n, unique=True))
    ids = list(range(1, n + 1))
    pos = dict(zip(ids, cells))
    vals = st.sampled_from([0.0, 0.5, 1.0, 5.5, 6.0])
    pu = {r: data.draw(st.lists(vals, min_size=len(MOVES), max_size=len(MOVES))) for r in ids}
    opts = {r: [m for m in range(len(MOVES)) if c.move_target(pos[r], m) is not None] for r in ids}
    assert _exhaustive(c, ids, pu, pos, opts) == _first_best(c, ids, pu, pos)


def test_hungarian_above_the_exhaustive_limit_matches_exhaustive():
    c = Corridor(1.0, 1)
    rng = np.random.default_rng(3)
    for _ in range(5):
        cells = rng.choice(c.n_cells, 5, replace=False)
        ids = [1, 2, 3, 4, 5]
        pos = dict(zip(ids, map(int, cells)))
        u = {r: list(rng.uniform(0, 6, len(MOVES))) for r in ids}
        a = joint_action(c, ids, u, pos, exhaustive_limit=4)   # Hungarian
        b = joint_action(c, ids, u, pos, exhaustive_limit=10)  # exhaustive
        assert a == b
    assert hungarian(np.array([[4.0, 1.0, 3.0], [2.0, 0.0, 5.0], [3.0, 2.0, 2.0]])) == [1, 0, 2]


def test_noncooperative_best_response_avoids_predicted_targets():
    c = Corridor(1.0, 0)
    kn = Knowledge(me=1, last_scan=np.full(9, -math.inf), positions={1: 4, 2: 0})
    u = payoffs(c, kn, 0.0, 0.5)
    assert best_response(u) == 0  # all equal: the lowest move index (E)
    assert noncoop_move(c, kn, {2: 5}, 0.0, 0.5) == 1  # E is a teammate's predicted target: NE
    assert best_response([0.0] * 9) == 0


def test_link_state_components_and_sequence_gaps():
    assert link_up(10, 9, 2) and link_up(10, 8, 2) and not link_up(10, 7, 2) and not link_up(10, None, 2)
    assert components([1, 2, 3, 4], [(1, 2), (3, 4)]) == [[1, 2], [3, 4]]
    assert components([1, 2, 3], [(2, 3)]) == [[1], [2, 3]]
    assert sequence_gaps([1, 2, 5, 6]) == 2 and sequence_gaps([254, 255, 1]) == 1
    # the closure of one epoch's link masks (bit q-1: hears q): a chain 1-2-3, 4 alone
    masks = {1: 0b010, 2: 0b101, 3: 0b010}
    assert closure(1, masks, 4) == [1, 2, 3] and closure(4, masks, 4) == [4]
    assert closure(1, {1: 0b010}, 3) == [1, 2]  # 2's mask unknown: still reached through 1's
    assert closure(1, masks, 3, dead={2}) == [1]  # a dead robot relays nothing
    assert closure(3, {2: 0b100}, 3) == [2, 3]  # one-way (2 hears 3): an undirected edge


def test_least_risk_entry_hider_cell_and_absent_move():
    c = Corridor(1.0, 1)  # width 6a
    x = least_risk_entry(c, np.array([[0.0, 0.0], [2.0, 0.0]]))
    assert x == pytest.approx(c.width)
    assert least_risk_cell(c, np.array([c.centre(0)])) == c.cell(2, 5)
    cen = c.centre_cell()
    assert absent_move(c, cen) == STAY
    here = c.cell(0, 0)
    nxt = c.move_target(here, absent_move(c, here))
    assert np.hypot(*(c.centre(nxt) - c.centre(cen))) < np.hypot(*(c.centre(here) - c.centre(cen)))


def test_deployment_pure_functions():
    from agents.igd.deploy import assign_slots, step_count, step_towards, wander_move

    c = Corridor(1.0, 0)
    assert c.line_formation(3) == [1, 4, 7] and c.formation(3) == [0, 4, 8]
    c1 = Corridor(1.0, 1)
    assert c1.line_formation(6) == [1, 7, 13, 4, 10, 16] and c1.formation(6) == [0, 7, 14, 3, 10, 17]
    # every line slot is one king move from its diagonal cell (Prop. 7.1 after eq. 7.17)
    assert all(step_count(c1, a, b) <= 1 for a, b in zip(c1.line_formation(6), c1.formation(6)))
    # the assignment: fewest moves in total, the same whatever order the robots are listed in
    cells = {1: 8, 2: 0, 3: 3}
    a = assign_slots(c, cells, c.line_formation(3))
    assert a == assign_slots(c, dict(reversed(list(cells.items()))), c.line_formation(3))
    assert sorted(a.values()) == [0, 1, 2]
    assert sum(step_count(c, cells[r], c.line_formation(3)[s]) for r, s in a.items()) == 3
    assert a[1] == 2 and a[2] == 0  # r1 at 8 -> 7, r2 at 0 -> 1, r3 at 3 -> 4
    # step_towards: one move nearer, "stay" on the goal; from 0 to 8 the diagonal NE
    assert step_towards(c, 0, 8) == 1 and step_towards(c, 4, 4) == STAY
    assert c.move_target(6, step_towards(c, 6, 2)) == 4
    # wander: a feasible move, a pure function of (seed, robot, epoch)
    m = [wander_move(c, 0, 5, 1, e) for e in range(40)]
    assert m == [wander_move(c, 0, 5, 1, e) for e in range(40)]
    assert set(m) <= {0, 1, 2} and len(set(m)) == 3  # from the corner: E, NE, N only
