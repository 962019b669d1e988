"""Obstacle navigation (Ch. 8–10), the pure parts: shapes, the sensor, the constructions of θd,
the gap choice and the resultant heading against hand-computed cases, the safety extension."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.nav.laws import (
    NavParams,
    clusters,
    follower_target,
    gaps,
    make_safe,
    mpesa_step,
    pesa_points,
    pesa_step,
    plan,
    segment_clearance,
    trap_step,
    turn_then_drive,
    widest_gap,
)
from picket.config import ConfigError
from picket.obstacles import CircleObs, EllipseObs, PolygonObs, gap_between, hit_points, scan
from picket.scenarios.nav import FieldSpec, parse, random_field, resolve


# ---------------------------------------------------------------- shapes and the sensor
def test_circle_distance_and_ray():
    c = CircleObs(0.0, 0.0, 1.0)
    assert c.distance(np.array([[3.0, 0.0], [0.0, 0.0], [0.0, 0.5]])).tolist() == [2.0, -1.0, -0.5]
    t = c.ray(np.array([-3.0, 0.0]), np.array([[1.0, 0.0], [0.0, 1.0], [math.sqrt(0.5), math.sqrt(0.5)]]), 5.0)
    assert t[0] == pytest.approx(2.0, abs=1e-12)
    assert math.isinf(t[1]) and math.isinf(t[2])
    assert math.isinf(c.ray(np.array([-3.0, 0.0]), np.array([[1.0, 0.0]]), 1.5)[0])  # beyond R


def test_ellipse_distance_exact_cases():
    e = EllipseObs(0.0, 0.0, 3.0, 1.0)
    d = e.distance(np.array([[5.0, 0.0], [0.0, 4.0], [0.0, 0.0], [2.5, 0.0]]))
    assert d[0] == pytest.approx(2.0, abs=1e-9)
    assert d[1] == pytest.approx(3.0, abs=1e-9)
    assert d[2] == pytest.approx(-1.0, abs=1e-9)  # centre: nearest boundary at (0, ±1)
    # on the major axis inside, off-axis nearest point: x* = a² q / (a² − b²) (here 2.8125)
    x = 9 * 2.5 / 8
    assert -d[3] == pytest.approx(math.hypot(2.5 - x, math.sqrt(1 - (x / 3) ** 2)), abs=1e-9)
    # rotated: the same numbers in the rotated frame
    r = EllipseObs(1.0, 2.0, 3.0, 1.0, math.pi / 2)
    assert r.distance(np.array([[1.0, 7.0]]))[0] == pytest.approx(2.0, abs=1e-9)
    assert r.ray(np.array([1.0, -5.0]), np.array([[0.0, 1.0]]), 10.0)[0] == pytest.approx(4.0, abs=1e-12)


def test_ellipse_distance_matches_brute_force():
    e = EllipseObs(0.5, -0.2, 2.0, 0.7, 0.6)
    th = np.linspace(0, 2 * math.pi, 400001)
    c, s = math.cos(0.6), math.sin(0.6)
    pts = np.c_[2.0 * np.cos(th), 0.7 * np.sin(th)] @ np.array([[c, -s], [s, c]]).T + (0.5, -0.2)
    P = np.random.default_rng(3).uniform(-3, 3, (60, 2))
    bf = np.min(np.hypot(*(P[:, None, :] - pts[None]).transpose(2, 0, 1)), axis=1)
    assert np.max(np.abs(np.abs(e.distance(P)) - bf)) < 1e-6


def test_polygon_distance_and_ray():
    sq = PolygonObs(((1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)))  # clockwise in: stored ccw
    assert sq.distance(np.array([[0.0, 0.0], [3.0, 0.0], [2.0, 2.0], [0.5, 0.0]])).tolist() == \
        pytest.approx([-1.0, 2.0, math.sqrt(2.0), -0.5])
    t = sq.ray(np.array([-3.0, 0.0]), np.array([[1.0, 0.0], [-1.0, 0.0]]), 5.0)
    assert t[0] == pytest.approx(2.0) and math.isinf(t[1])


def test_scan_returns_first_hit_and_which():
    obs = [CircleObs(3.0, 0.0, 1.0), CircleObs(6.0, 0.0, 1.0), CircleObs(0.0, 3.0, 0.5)]
    r, who = scan((0.0, 0.0), obs, 5.0, 4)  # rays at 0, 90, 180, 270 degrees
    assert r[0] == pytest.approx(2.0) and who[0] == 0
    assert r[1] == pytest.approx(2.5) and who[1] == 2
    assert math.isinf(r[2]) and who[2] == -1
    h = hit_points((0.0, 0.0), r)
    assert h[0].tolist() == pytest.approx([2.0, 0.0]) and np.isnan(h[2]).all()


def test_gap_between():
    assert gap_between(CircleObs(0, 0, 1), CircleObs(5, 0, 1)) == pytest.approx(3.0, abs=1e-9)
    assert gap_between(CircleObs(0, 0, 1), CircleObs(1, 0, 1)) == 0.0


# ---------------------------------------------------------------- PESA (Ch. 8)
def test_pesa_theta_d_hand_computed():
    """Chord p1 = (0,0) → p2 = (4,0), ε = 1, robot above: L1 = 4, θd = atan(2ε/L1) = atan(1/2),
    a move of L1/2 = 2 tilted up by θd: target (2 cos θd, 1 + 2 sin θd) = (1.788854, 1.894427)."""
    st = pesa_step(np.array([0.0, 1.0]), np.array([0.0, 0.0]), np.array([4.0, 0.0]), 1.0)
    assert st.rule == "pesa"
    assert st.info["L1"] == 4.0
    assert st.info["theta_d"] == pytest.approx(math.atan(0.5), abs=1e-15)
    assert st.heading == pytest.approx(math.atan(0.5), abs=1e-15)
    assert st.length == 2.0
    assert st.target == pytest.approx((4 / math.sqrt(5), 1 + 2 / math.sqrt(5)), abs=1e-12)
    assert st.info["p3"] == [2.0, 0.0] and st.info["p4"] == pytest.approx([2.0, 1.0])
    # robot below the chord: tilted down, mirror image
    st2 = pesa_step(np.array([0.0, -1.0]), np.array([0.0, 0.0]), np.array([4.0, 0.0]), 1.0)
    assert st2.heading == pytest.approx(-math.atan(0.5), abs=1e-15)
    assert st2.info["p4"] == pytest.approx([2.0, -1.0])


def test_pesa_degenerate_chord_is_hold():
    st = pesa_step(np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([1.0, 0.0]), 1.0)
    assert st.rule == "hold" and st.length == 0.0


# ---------------------------------------------------------------- gaps (Ch. 9, 10)
def _two_walls() -> np.ndarray:
    """16 rays from the origin; obstacle A seen on rays 14, 15 at (4,−3), (4,−1); obstacle B on
    rays 1, 2 at (4,1), (4,3): one gap, from (4,−1) to (4,1), 2 m wide, straight ahead."""
    h = np.full((16, 2), np.nan)
    h[14], h[15], h[1], h[2] = (4.0, -3.0), (4.0, -1.0), (4.0, 1.0), (4.0, 3.0)
    return h


def test_clusters_and_wraparound():
    h = _two_walls()
    cl = clusters(h, 2.5)
    assert cl == [[1, 2], [14, 15]]
    ring = hit_points((0.0, 0.0), np.full(8, 1.0))
    assert clusters(ring, 1.0) == [list(range(8))]  # all joined: one obstacle all round
    ring2 = ring.copy()
    ring2[3] = np.nan
    assert clusters(ring2, 1.0) == [[4, 5, 6, 7, 0, 1, 2]]  # starts after the break, wraps


def test_gap_selection_widest_ahead():
    h = np.full((16, 2), np.nan)
    h[1], h[2] = (3.0, 1.0), (3.0, 2.0)          # obstacle P (ahead, left)
    h[5], h[6] = (-1.0, 3.0), (-2.0, 3.0)        # obstacle Q (behind, left)
    h[14], h[15] = (3.0, -2.0), (3.0, -0.5)      # obstacle S (ahead, right)
    cl = clusters(h, 1.6)
    assert cl == [[1, 2], [5, 6], [14, 15]]
    gs = gaps(np.zeros(2), h, cl)
    widths = sorted(round(g.width, 6) for g in gs)
    assert widths == sorted([round(math.hypot(3 - -1, 2 - 3), 6), round(math.hypot(-2 - 3, 3 - -2), 6), 1.5])
    p = NavParams(eps=0.5, R=5.0)
    g = widest_gap(np.zeros(2), np.array([10.0, 0.0]), gs, p)
    # the widest gap (Q to S, 7.07 m, round the back: bearing 225°) is not ahead; of the two ahead,
    # 4.12 m (P to Q) beats 1.5 m (S to P)
    assert g.width == pytest.approx(math.hypot(4.0, 1.0))
    # (9.10): a gap narrower than 2(r + ε) is not passable
    p2 = NavParams(eps=0.8, R=5.0)
    only_narrow = [x for x in gs if x.width < 2.0]
    assert widest_gap(np.zeros(2), np.array([10.0, 0.0]), only_narrow, p2) is None


def test_mpesa_heading_hand_computed():
    """The symmetric gap: ℓ1 at −atan(1/4), δ = 2·atan(1/4), L1 = 2 both, ε = 0.5:
    α = atan(2ε/L1) = atan(1/2); the resultant of 2·(cos α, sin α) and 2·(cos(δ−α), sin(δ−α))
    points at β = δ/2 from ℓ1, i.e. straight ahead; the step is min(L1)/2 = 1 (9.13)."""
    h = _two_walls()
    cl = clusters(h, 2.5)
    g = gaps(np.zeros(2), h, cl)
    gap = next(x for x in g if x.width == 2.0)
    st = mpesa_step(np.zeros(2), gap, h, cl, NavParams(eps=0.5, R=5.0))
    a = math.atan(0.5)
    d = 2 * math.atan(0.25)
    assert st.info["alpha1"] == pytest.approx(a) and st.info["delta"] == pytest.approx(d)
    bx, by = 2 * math.cos(a) + 2 * math.cos(d - a), 2 * math.sin(a) + 2 * math.sin(d - a)
    assert st.info["beta"] == pytest.approx(math.atan2(by, bx), abs=1e-12)
    assert st.heading == pytest.approx(0.0, abs=1e-12)
    assert st.length == pytest.approx(1.0)
    # (9.12) as written: cos(α1 + α2); the resultant of (9.15): cos(α1 − (δ − α2)); they differ
    assert st.info["L_9_12"] == pytest.approx(0.5 * math.sqrt(8 + 8 * math.cos(2 * a)), abs=1e-12)
    assert st.info["L_resultant"] == pytest.approx(0.5 * math.hypot(bx, by), abs=1e-12)
    assert st.info["L_resultant"] == pytest.approx(0.5 * math.sqrt(8 + 8 * math.cos(2 * a - d)), abs=1e-12)
    assert abs(st.info["L_9_12"] - st.info["L_resultant"]) > 0.1
    assert st.target == pytest.approx((1.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("reading,i_len", [("length", math.hypot(0.5, 0.5)), ("quarter", 0.5)])
def test_trap_heading_hand_computed(reading, i_len):
    """Ch. 10 on the same gap: α2 = atan(4ε/L1) = π/4, α3 = δ − α2, I = √((L1/4)² + ε²) (the
    j''-leg's length, default) or L1/4, β = atan((ε + I sin α3)/(L1/4 + I cos α3)) from ℓ1
    (10.13), length (10.12)."""
    h = _two_walls()
    cl = clusters(h, 2.5)
    gap = next(x for x in gaps(np.zeros(2), h, cl) if x.width == 2.0)
    p = NavParams(eps=0.5, R=5.0, alpha_height=4.0, trap_I=reading)
    st = trap_step(np.zeros(2), gap, h, cl, p)
    d = 2 * math.atan(0.25)
    a3 = d - math.pi / 4
    assert st.info["I"] == pytest.approx(i_len, abs=1e-12)
    x, y = 0.5 + i_len * math.cos(a3), 0.5 + i_len * math.sin(a3)
    assert st.info["alpha3"] == pytest.approx(a3, abs=1e-12)
    assert st.heading == pytest.approx(-math.atan(0.25) + math.atan2(y, x), abs=1e-12)
    assert st.length == pytest.approx(math.hypot(x, y), abs=1e-12)


def test_pesa_points_are_the_extremes_of_an_exact_square():
    """(8.2) on a rectangle [1, 3] × [−1.5, 1.5] seen from the origin with 8 rays: rays 7, 0, 1
    hit the face x = 1 at y = −1, 0, 1; the rays at ±90° miss. The extreme visible points are
    (1, ∓1); ray 0 hits the nearest point (1, 0)."""
    sq = PolygonObs(((1.0, -1.5), (3.0, -1.5), (3.0, 1.5), (1.0, 1.5)))
    r, _ = scan((0.0, 0.0), [sq], 5.0, 8)
    hits = hit_points((0.0, 0.0), r)
    cl = clusters(hits, 2.0)
    assert len(cl) == 1
    pts = hits[cl[0]]
    assert np.allclose(pts, [[1.0, -1.0], [1.0, 0.0], [1.0, 1.0]], rtol=0, atol=1e-12)
    p1, p2 = pesa_points(np.zeros(2), pts, +1)  # p1: the travel-side (counter-clockwise) extreme
    assert p1.tolist() == pytest.approx([1.0, 1.0], abs=1e-12) and p2.tolist() == pytest.approx([1.0, -1.0], abs=1e-12)
    p1, p2 = pesa_points(np.zeros(2), pts, -1)
    assert p1.tolist() == pytest.approx([1.0, -1.0], abs=1e-12) and p2.tolist() == pytest.approx([1.0, 1.0], abs=1e-12)
    p1, p2 = pesa_points(np.zeros(2), pts, +1, "nearest")
    assert p1.tolist() == pytest.approx([1.0, 0.0], abs=1e-12) and p2.tolist() == pytest.approx([1.0, 1.0], abs=1e-12)
    # the PESA step on the extreme chord (ε = 0.6: hits 1 m apart are one obstacle): L1 = 2,
    # θd = atan(2ε / 2), move L1/2 = 1 m at θd off ℓ1 (robot → p1, at side·45°), away from the face
    st, side = plan("pesa", np.zeros(2), np.array([10.0, 0.0]), hits, NavParams(eps=0.6, R=5.0))
    assert st.rule == "pesa" and st.info["L1"] == pytest.approx(2.0, abs=1e-12) and st.info["frame"] == "l1"
    a = math.atan(0.6)
    assert st.info["theta_d"] == pytest.approx(a, abs=1e-12)
    assert st.length == pytest.approx(1.0, abs=1e-12)
    assert st.heading == pytest.approx(side * (math.pi / 4 + a), abs=1e-12)
    # the nearest-point reading: θd off the chord (1, 0) → (1, side), tilted to the robot's side (−x)
    st, side = plan("pesa", np.zeros(2), np.array([10.0, 0.0]), hits, NavParams(eps=0.6, R=5.0, pesa_points="nearest"))
    assert st.info["L1"] == pytest.approx(1.0, abs=1e-12) and st.info["frame"] == "chord"
    b = math.atan(1.2)
    assert st.target == pytest.approx((-0.5 * math.sin(b), side * 0.5 * math.cos(b)), abs=1e-12)


def test_plan_rules():
    p = NavParams(eps=0.5, R=3.0)
    empty = np.full((36, 2), np.nan)
    st, side = plan("pesa", np.zeros(2), np.array([10.0, 0.0]), empty, p)
    assert st.rule == "free" and st.length == pytest.approx(2.5) and side == 0  # R − ε
    st, _ = plan("pesa", np.zeros(2), np.array([1.0, 0.0]), empty, p)
    assert st.rule == "goal" and st.target == (1.0, 0.0)
    r, _ = scan((0.0, 0.0), [CircleObs(2.5, 0.0, 1.0)], 3.0, 360)
    hits = hit_points((0.0, 0.0), r)
    st, side = plan("pesa", np.zeros(2), np.array([10.0, 0.0]), hits, p)
    assert st.rule == "pesa" and side in (-1, 1)


def test_segment_clearance_uses_the_polyline():
    line = [np.array([[1.0, -1.0], [1.0, 1.0]])]  # two hits; the wall between them counts
    assert segment_clearance(np.zeros(2), np.array([2.0, 0.0]), line) == 0.0
    assert segment_clearance(np.zeros(2), np.array([0.5, 0.0]), line) == pytest.approx(0.5)


def test_safety_extension_turns_away_from_the_wall():
    r, _ = scan((0.0, 0.0), [PolygonObs(((1.0, -3.0), (2.0, -3.0), (2.0, 3.0), (1.0, 3.0)))], 3.0, 360)
    hits = hit_points((0.0, 0.0), r)
    p = NavParams(eps=0.5, R=3.0)
    from agents.nav.laws import Step

    bad = Step("pesa", 0.0, 1.0, (1.0, 0.0))  # straight into the wall
    good = make_safe(bad, np.zeros(2), hits, p)
    assert good.adjusted
    end = np.array(good.target)
    assert segment_clearance(np.zeros(2), end, [hits[np.isfinite(hits[:, 0])]]) >= 0.5 - 1e-9
    ok = Step("pesa", math.pi, 1.0, (-1.0, 0.0))  # away from it: unchanged
    assert make_safe(ok, np.zeros(2), hits, p) is ok


# ---------------------------------------------------------------- tracking and the chain rule
def test_turn_then_drive():
    v, w = turn_then_drive((0.0, 0.0, 0.0), (0.0, 1.0), 0.5, 2.0, 0.05)
    assert v == 0.0 and w == 2.0  # π/2 to turn at 2 rad/s: turn in place
    v, w = turn_then_drive((0.0, 0.0, math.pi / 2), (0.0, 1.0), 0.5, 2.0, 0.05)
    assert v == 0.5 and w == pytest.approx(0.0, abs=1e-12)
    v, w = turn_then_drive((0.0, 0.99, math.pi / 2), (0.0, 1.0), 0.5, 2.0, 0.05)
    assert v == pytest.approx(0.2)  # the last bit: dist/dt, lands on the point


def test_follower_moves_only_where_the_predecessor_has_been():
    path = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (2.0, 0.0)}
    assert follower_target(path, 0, 1) is None  # predecessor stands at point 1
    assert follower_target(path, 0, 2) == 1  # it has moved on to 2: I may go to 1
    assert follower_target(path, 1, 5) == 2
    assert follower_target(path, 2, 9) is None  # I do not know point 3 yet


# ---------------------------------------------------------------- scenarios
def test_random_field_is_a_function_of_the_seed_and_keeps_the_gap():
    fl = FieldSpec(n=8, bounds=((0.0, -5.0), (20.0, 5.0)), min_gap=1.5, keep_clear=1.0)
    a = random_field(fl, 7, [(0.0, 0.0)], [])
    b = random_field(fl, 7, [(0.0, 0.0)], [])
    c = random_field(fl, 8, [(0.0, 0.0)], [])
    assert a == b and a != c and len(a) == 8
    obs = [o.build() for o in a]
    assert all(gap_between(x, y, 360) >= 1.5 for k, x in enumerate(obs) for y in obs[k + 1:])


def test_nav_scenario_errors_name_the_field():
    from picket.scenarios.load import parse as parse_any

    with pytest.raises(ConfigError, match="^kind: unknown scenario kind 'navv'"):
        parse_any({"kind": "navv", "name": "x"})
    with pytest.raises(ConfigError, match="robots.bogus"):
        parse_any({"kind": "nav", "name": "x", "robots": {"bogus": 1}})
    with pytest.raises(ConfigError, match="robots.law"):
        parse({"kind": "nav", "name": "x", "robots": {"law": "pesaa"}})
    with pytest.raises(ConfigError, match="obstacles"):
        parse({"kind": "nav", "name": "x", "obstacles": [{"kind": "polygon", "vertices": [[0, 0], [1, 0]]}]})
    with pytest.raises(ConfigError, match="vertices"):
        parse({"kind": "nav", "name": "x", "obstacles": [{"kind": "polygon",
                                                           "vertices": [[0, 0], [2, 0], [1, 0.2], [1, 2]]}]})
    with pytest.raises(ConfigError, match="robots.start"):
        resolve(parse({"kind": "nav", "name": "x", "robots": {"n": 1, "start": [[0.0, 0.0, 0.0]]},
                       "obstacles": [{"kind": "circle", "centre": [0.0, 0.0], "radius": 1.0}]}))


def test_dm_unit_scales_lengths_and_speeds():
    sc = resolve(parse({"kind": "nav", "name": "x", "unit": "dm", "sensor": {"R": 8.0},
                        "robots": {"n": 1, "eps": 2.0, "v": 5.0, "goal": [30.0, 0.0]},
                        "obstacles": [{"kind": "circle", "centre": [10.0, 5.0], "radius": 2.0}]}))
    assert sc.sensor.R == pytest.approx(0.8) and sc.robots.eps == pytest.approx(0.2)
    assert sc.robots.v == pytest.approx(0.5) and sc.robots.goal == pytest.approx((3.0, 0.0))
    assert sc.obstacles[0].centre == pytest.approx((1.0, 0.5)) and sc.obstacles[0].radius == pytest.approx(0.2)


def test_navigation_laws_registry_matches_the_scenario_schema():
    from agents.nav.registry import NAV_LAWS
    from picket.scenarios.nav import LAWS

    assert NAV_LAWS.names() == sorted(LAWS)
