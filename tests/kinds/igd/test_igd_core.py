"""IGD's pure core: corridor geometry, payoff (7.23), the cooperative
joint action (checked against brute force), the non-cooperative best response, link state."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.igd.game import (
    Knowledge,
    Weights,
    absent_move,
    best_response,
    closure,
    components,
    hungarian,
    joint_action,
    link_up,
    mu4_age,
    mu4_distance,
    noncoop_move,
    payoffs,
    sequence_gaps,
)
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


def _exact_least_risk(c, cells, points):
    """The reference rule in exact arithmetic, lengths in cells (a): each candidate's squared
    distance to the nearest robot at the centre of one of ``cells`` as a Fraction, the largest
    winning and ties going to the lowest index. ``points``: (x, y) of the candidates, in cells."""
    from fractions import Fraction as F

    rob = [(F(2 * c.rc(s)[1] + 1, 2), F(2 * c.rc(s)[0] + 1, 2)) for s in cells]
    d2 = [min((x - rx) ** 2 + (y - ry) ** 2 for rx, ry in rob) for x, y in points]
    return d2.index(max(d2))


def test_least_risk_ties_go_to_the_documented_rule_not_to_rounding():
    """Robots on cell centres: the hider's cell and the crosser's entry by the exact rule (rational
    arithmetic in cells) for every set of 1–3 robots of k = 0 and k = 1 (cells; entries: k = 0).
    Under the old float argmax these cases chose by the last bit of a distance: robots on 0, 2, 7
    (k = 0) hid the hider in cell 3, not 1; on 0, 5 (k = 1) in 15, not 14; robots along ∂L1 (0, 1, 2)
    sent the crosser in at x = 3a, not 0 — 1, 118 and 2 of those sets went wrong."""
    from fractions import Fraction as F

    c0, c1 = Corridor(1.0, 0), Corridor(1.0, 1)
    assert least_risk_cell(c0, c0.centres[[0, 2, 7]]) == 1
    assert least_risk_cell(c1, c1.centres[[0, 5]]) == 14 and least_risk_cell(c1, c1.centres[[1, 4]]) == 12
    assert least_risk_entry(c0, c0.centres[[0, 1, 2]]) == 0.0 and least_risk_entry(c0, c0.centres[[3, 4, 5]]) == 0.0
    assert least_risk_entry(c1, c1.centres[[2, 3]]) == 0.0
    for c in (c0, c1):
        centres = [(F(2 * col + 1, 2), F(2 * row + 1, 2)) for row, col in map(c.rc, range(c.n_cells))]
        entries = [(F(i * c.cols, 199), F(0)) for i in range(200)]
        xs = np.linspace(0.0, c.width, 200)
        for n in (1, 2, 3):
            for cells in itertools.combinations(range(c.n_cells), n):
                rob = c.centres[list(cells)]
                assert least_risk_cell(c, rob) == _exact_least_risk(c, cells, centres), cells
                if c is c0:
                    assert least_risk_entry(c, rob) == xs[_exact_least_risk(c, cells, entries)], cells


def _wants_centre(c, me, positions):
    """Knowledge under which the centre cell 4 is the one cell worth a move: every other cell was
    scanned a moment ago (μ4 ≈ 0), cell 4 never (μ4 = 1)."""
    last = np.full(c.n_cells, 9.9)
    last[4] = -math.inf
    return Knowledge(me=me, last_scan=last, positions=positions)


def test_outsiders_are_kept_out_of_the_way_no_avoidable_co_location():
    """k = 0: a component {r2 on 3, r3 on 6} and r1 on 2, outside it (its record shared in
    TEAM_CELLS, one epoch old), all wanting the centre 4. Under "ignore" (before issue #17) the joint
    action sends r3 to 4 while r1, deciding alone, goes there too: a co-location. Under the
    default "yield" the members, of higher id, keep r1's reach free, so no move r1 can make meets
    theirs; the other way round (the outsider of higher id, r3 on 6 with members r1 on 2, r2 on 3)
    the outsider keeps the members' reaches free, so whatever the members do it meets none."""
    from agents.igd.outside import kept_free, merge_records

    c = Corridor(1.0, 0)
    lam, now = 0.5, 10.0

    def members_targets(comp, pos, rule, outsider_records):
        recs = merge_records({r: outsider_records for r in comp}, exclude=comp)
        free = {r: kept_free(c, recs, rule, 4, r) - {pos[r]} for r in comp}
        u = {r: payoffs(c, _wants_centre(c, r, pos), now, lam, blocked=free[r]) for r in comp}
        ja = joint_action(c, comp, u, pos, blocked=free)
        return {r: c.move_target(pos[r], m) for r, m in ja.items()}

    alone = noncoop_move(c, _wants_centre(c, 1, {1: 2}), {}, now, lam)  # r1 knows nothing of their moves
    assert c.move_target(2, alone) == 4
    reach_r1 = {c.move_target(2, m) for m in range(len(MOVES))} - {None}
    pos = {2: 3, 3: 6}
    old = members_targets([2, 3], pos, "ignore", {1: (2, 1)})
    assert 4 in old.values()  # a member and r1 on cell 4
    new = members_targets([2, 3], pos, "yield", {1: (2, 1)})
    assert not set(new.values()) & reach_r1 and new == members_targets([3, 2], pos, "yield", {1: (2, 1)})
    assert members_targets([2, 3], pos, "cell", {1: (2, 1)}) == old  # its cell alone does not help here
    # the outsider of the higher id yields: r3 alone on 6, the component {r1 on 2, r2 on 3}
    recs = {1: (2, 1), 2: (3, 1)}
    reaches = {c.move_target(x, m) for x in (2, 3) for m in range(len(MOVES))} - {None}
    for rule, clash in (("ignore", True), ("yield", False)):
        m3 = noncoop_move(c, _wants_centre(c, 3, {3: 6}), {}, now, lam, also=kept_free(c, recs, rule, 4, 3) - {6})
        assert (c.move_target(6, m3) in reaches - {6}) == clash, rule  # its own cell the members keep free
    members = members_targets([1, 2], {1: 2, 2: 3}, "yield", {3: (6, 1)})
    assert 4 in members.values() and 6 not in members.values()  # they take the centre, off r3's cell
    # a record as old as the absent timeout no longer counts; the rule must be one of the four
    assert kept_free(c, {1: (2, 4)}, "yield", 4, 3) == set() and kept_free(c, {1: (2, 3)}, "cell", 4, 3) == {2}


def test_lone_robots_meet_at_the_centre_instead_of_piling_onto_it():
    """Alg. 7.2 with the default "yield": r1 on 2 and r2 on 6, both alone and heading for the centre
    4; r2 (the higher id) keeps r1's reach free and steps beside the centre, r1 takes it — they
    meet (in range) instead of both landing on 4, as before issue #17."""
    from agents.igd.outside import kept_free

    c = Corridor(1.0, 0)
    assert c.move_target(2, absent_move(c, 2)) == 4 and c.move_target(6, absent_move(c, 6)) == 4  # "ignore"
    t1 = c.move_target(2, absent_move(c, 2, kept_free(c, {2: (6, 0)}, "yield", 4, 1) - {2}))
    t2 = c.move_target(6, absent_move(c, 6, kept_free(c, {1: (2, 0)}, "yield", 4, 2) - {6}))
    assert (t1, t2) == (4, 7)
    assert absent_move(c, 2, {4, 1, 5}) == STAY  # no nearer free cell: it waits


def test_co_located_counts_live_robots_only():
    from world.igd.sim import co_located

    c = Corridor(1.0, 0)
    xy = np.array([c.centre(4), c.centre(4) + [0.2, 0.0], c.centre(0)])
    assert co_located(c, xy, np.zeros(3, bool)) and not co_located(c, xy, np.array([False, True, False]))
    assert not co_located(c, c.centres[[0, 4, 8]], np.zeros(3, bool))


def test_heading_cell_of_a_moving_robot():
    """A robot moves straight from a cell centre to a king neighbour's: two positions a tick apart
    give its target all along the move (both halves), at rest the cell it is in."""
    from picket.corridor import heading_cell

    c = Corridor(1.0, 0)
    for a, b in ((0, 4), (3, 4), (5, 4), (8, 4), (4, 2), (1, 0)):
        pa, pb = c.centre(a), c.centre(b)
        for lam in (0.02, 0.3, 0.5, 0.7, 0.98):
            p0, p1 = pa + (lam - 0.01) * (pb - pa), pa + lam * (pb - pa)
            assert heading_cell(c, p0, p1, 1e-9) == b, (a, b, lam)
    assert heading_cell(c, c.centre(2), c.centre(2), 1e-9) == 2
    assert heading_cell(c, c.centre(0) + [0.3, 0.3], c.centre(0) + [0.3, 0.3], 1e-9) == 0


def test_joint_action_uses_a_kept_free_cell_only_when_no_other_joint_action_exists():
    """Cells kept free for outsiders cost more than any sum of payoffs: avoided whenever distinct
    targets allow, used when they do not — two members already on one cell (a latency fault made
    that happen; a hard ban then left no joint action at all)."""
    c = Corridor(1.0, 0)
    u = {1: [1.0] * 9, 2: [1.0] * 9}
    free = {r: set(range(9)) - {0, 1} for r in (1, 2)}  # only cells 0 and 1 open
    ja = joint_action(c, [1, 2], u, {1: 0, 2: 1}, blocked=free)
    assert {c.move_target(0, ja[1]), c.move_target(1, ja[2])} == {0, 1}
    ja = joint_action(c, [1, 2], u, {1: 4, 2: 4}, blocked={r: set(range(9)) - {4} for r in (1, 2)})
    targets = [c.move_target(4, ja[r]) for r in (1, 2)]
    assert len(set(targets)) == 2 and 4 in targets  # one stays, one has to move into a kept cell
    for lim in (1, 4):  # the Hungarian method too
        ja = joint_action(c, [1, 2, 3], {r: [1.0] * 9 for r in (1, 2, 3)}, {1: 0, 2: 1, 3: 2}, lim,
                          blocked={r: {3, 4, 5, 6, 7, 8} for r in (1, 2, 3)})
        assert sorted(c.move_target(p, ja[r]) for r, p in ((1, 0), (2, 1), (3, 2))) == [0, 1, 2]
