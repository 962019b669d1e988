import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from picket.geometry import (
    Arc,
    Circle,
    ConvexPolygon,
    Disk,
    Polyline,
    alpha,
    beta,
    beta_dense,
    cell_diameter,
    cells_at,
    kth_margin,
    threat,
)


def test_polyline_arc_length_point_project():
    p = Polyline(((0.0, 0.0), (3.0, 0.0), (3.0, 4.0)))
    assert p.length == 7.0
    assert np.allclose(p.point(1.5), [1.5, 0.0])
    assert np.allclose(p.point(5.0), [3.0, 2.0])
    assert np.allclose(p.point(np.array([0.0, 7.0, 99.0])), [[0, 0], [3, 4], [3, 4]])
    assert p.project(np.array([1.0, -2.0])) == 1.0
    assert p.project(np.array([5.0, 1.0])) == 4.0


def test_polyline_crossing():
    s = Polyline(((0.0, 0.0), (20.0, 0.0)))
    tau, c = s.crossing(np.array([4.0, 1.0]), np.array([6.0, -1.0]))
    assert tau == pytest.approx(0.5) and c == pytest.approx(5.0)
    assert s.crossing(np.array([4.0, 1.0]), np.array([6.0, 0.5])) is None
    assert s.crossing(np.array([-4.0, 1.0]), np.array([-2.0, -1.0])) is None  # outside S


def test_arc_length_point_project_crossing():
    a = Arc((0.0, 0.0), 10.0, math.radians(180), math.radians(270))
    assert a.length == pytest.approx(10 * math.pi / 2)
    assert np.allclose(a.point(0.0), [-10.0, 0.0])
    assert np.allclose(a.point(a.length), [0.0, -10.0], atol=1e-12)
    assert a.project(np.array([-3.0, -3.0])) == pytest.approx(a.length / 2)
    tau, s = a.crossing(np.array([-5.0, -5.0]), np.array([-9.0, -9.0]))
    assert s == pytest.approx(a.length / 2)
    assert tau == pytest.approx((10 / math.sqrt(2) - 5) / 4)
    # clockwise arc
    b = Arc((0.0, 0.0), 1.0, math.radians(90), 0.0)
    assert np.allclose(b.point(math.pi / 2), [1.0, 0.0], atol=1e-12)
    assert Circle((0.0, 0.0), 2.0).length == pytest.approx(4 * math.pi)


def test_regions():
    sq = ConvexPolygon(((0, 0), (2, 0), (2, 2), (0, 2)))
    assert sq.contains(np.array([1.0, 1.0])) and not sq.contains(np.array([3.0, 1.0]))
    assert np.allclose(sq.project_inside(np.array([3.0, 1.0])), [2.0, 1.0])
    with pytest.raises(ValueError):
        ConvexPolygon(((0, 0), (2, 0), (1, 0.5), (2, 2), (0, 2)))
    d = Disk((0.0, 0.0), 2.0)
    assert np.allclose(d.project_inside(np.array([4.0, 0.0])), [2.0, 0.0])


def test_alpha_beta_exact():
    assert np.allclose(alpha(np.array([0.0, 0.0]), np.array([[3.0, 4.0], [0.0, 1.0]])), [5.0, 1.0])
    cs = np.array([2.0, 6.0, 10.0])
    s = np.array([0.0, 4.0, 5.0, 11.0])
    assert np.allclose(beta(cs, s, 1, 12.0), [2.0, 2.0, 1.0, 1.0])
    assert np.allclose(beta(cs, s, 2, 12.0), [6.0, 2.0, 3.0, 5.0])
    # closed curve wraps
    assert np.allclose(beta(np.array([1.0]), np.array([11.0]), 1, 12.0, closed=True), [2.0])


def test_threat_exact_straight():
    """W of (3.9): robots at 5 and 15 on [0, 20], intruder on S at x=10 (α = |s - 10|), V_R/V_I = 0.5.
    f(s) = β(s) − 0.5|s − 10|: at s = 0, 5 − 5 = 0; at s = 20, 5 − 5 = 0; at s = 10, 5 − 0 = 5."""
    S = Polyline(((0.0, 0.0), (20.0, 0.0)))
    w, s = threat(S, np.array([5.0, 15.0]), np.array([10.0, 0.0]), 0.5, 1, 0.5)
    assert w == pytest.approx(5.0) and s == pytest.approx(10.0)


def test_kth_margin():
    m, within = kth_margin(np.array([1.0, 4.8, 5.3]), 5.0, 1, 0.5, 20.0)
    assert m == pytest.approx(0.3) and within == [2, 3]
    m2, _ = kth_margin(np.array([1.0, 4.8, 5.3]), 5.0, 2, 0.5, 20.0)
    assert m2 == pytest.approx(0.2)


def test_cells_and_diameter():
    assert cells_at(np.array([2.0, 6.0, 10.0]), 12.0) == [(0.0, 4.0), (4.0, 8.0), (8.0, 12.0)]
    S = Polyline(((0.0, 0.0), (20.0, 0.0)))
    # straight S: D = (b − a)(1 − r)
    assert cell_diameter(S, (4.0, 8.0), 0.25, 0.01) == pytest.approx(3.0)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.lists(st.floats(0.0, 40.0), min_size=n, max_size=n), st.integers(1, n))),
    st.lists(st.floats(-1.0, 41.0), min_size=1, max_size=40), st.booleans())
def test_beta_by_neighbours_is_bit_equal_to_the_table(ck, s, grid):
    """β on an open S from the 2k robots around each point (O(m log n)) equals the whole (m, n)
    table's, bit for bit, ties and coincident robots included."""
    cs, k = ck
    cs = np.round(np.asarray(cs), 0) if grid else np.asarray(cs)  # grid: many ties
    pts = np.concatenate([np.asarray(s), cs, [0.0, 40.0]])
    assert np.array_equal(beta(cs, pts, k, 40.0), beta_dense(cs, pts, k, 40.0))
