import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.intercept.laws import (
    FLAG_COMPLIANT,
    InterceptInput,
    cell_guard,
    eps_general,
    eps_simplified,
    k_general,
    k_simplified,
    sub_segments,
)
from agents.intercept.registry import LAWS, NEEDS_CELL, SIEGE_LAWS
from picket.geometry import Arc, Polyline
from picket.scenarios.intercept import K1_LAWS

S10 = Polyline(((0.0, 0.0), (10.0, 0.0)))
R = 3.0 / 4.2


def inp(i, c, x, k=1, v_r=3.0, v_i=4.2, step=0.01, cell=None):
    return InterceptInput(i, len(c), k, {j + 1: v for j, v in enumerate(c)}, x, v_r, v_i, step, cell)


def test_simplified_law_hand_computed():
    """Robots at 2, 5, 8 on [0, 10], intruder at (5, 4): D points 0, 3.5, 6.5, 10.
    α(x, (3.5, 0)) = α(x, (6.5, 0)) = sqrt(18.25); α(x, P1) = α(x, P2) = sqrt(41)."""
    c, x = (2.0, 5.0, 8.0), (5.0, 4.0)
    a_mid, a_end = math.sqrt(18.25), math.sqrt(41.0)
    o1 = eps_simplified(inp(1, c, x), S10)
    assert o1.m_minus == pytest.approx(2.0 - R * a_end) and o1.m_plus == pytest.approx(1.5 - R * a_mid)
    assert o1.u == 3.0
    o2 = eps_simplified(inp(2, c, x), S10)
    assert o2.m_minus == o2.m_plus and o2.u == 0.0  # tie of (3.15): stay
    o3 = eps_simplified(inp(3, c, x), S10)
    assert o3.u == -3.0


def test_general_law_sup_on_subsegment():
    """V_I < V_R: the sup of (3.5) is inside the sub-segment. Robot at 5 alone on its right
    half [5, 10], intruder on S at s = 8 with V_R/V_I = 2: f(s) = (s − 5) − 2|s − 8| peaks at s = 8."""
    o = eps_general(inp(1, (5.0, 15.0), (8.0, 0.0), v_r=3.0, v_i=1.5, step=0.01), Polyline(((0, 0), (20, 0))))
    assert o.m_plus == pytest.approx(3.0, abs=1e-9) and o.s_plus == pytest.approx(8.0)
    assert o.m_minus == pytest.approx(0.0 - 2 * 3.0)  # s = 5: 0 − 2·3
    assert o.u == 3.0


def test_k_subsegments_eq_4_5():
    c = (1.0, 3.0, 5.0, 7.0, 9.0)
    assert sub_segments(inp(3, c, (0, 0), k=2), 10.0) == ((3.0, 4.0), (6.0, 7.0))
    assert sub_segments(inp(2, c, (0, 0), k=2), 10.0) == ((0.0, 2.0), (4.0, 5.0))
    assert sub_segments(inp(4, c, (0, 0), k=2), 10.0) == ((5.0, 6.0), (8.0, 10.0))


def test_k_closers_eq_4_7():
    c = (1.0, 3.0, 5.0, 7.0, 9.0)
    lo = k_simplified(inp(1, c, (5.0, 5.0), k=2), S10)
    hi = k_general(inp(5, c, (5.0, 5.0), k=2), S10)
    assert (lo.u, lo.flags, lo.role) == (3.0, FLAG_COMPLIANT, "closer")
    assert (hi.u, hi.flags) == (-3.0, FLAG_COMPLIANT)


def test_registry_has_every_law():
    assert {"eps_general", "eps_simplified", "k_general", "k_simplified", "balanced", "cell_guard"} <= set(LAWS.names())
    with pytest.raises(KeyError):
        LAWS.add("eps_general", lambda *a: None)


def test_cell_guard_steers_to_the_balance_point():
    """Cell [0, 4], intruder on S at s = 2 (g(s) = r|s − 2|): L = max(s − g) at s = 4, U = min(s + g)
    at s = 0; p* = (L + U)/2 = 2 exactly, by symmetry."""
    o = cell_guard(inp(1, (1.0, 6.0), (2.0, 0.0), cell=(0.0, 4.0)), S10, 0.05)
    assert o.s_plus == pytest.approx(2.0, abs=1e-9)
    assert o.u == 3.0  # (2 − 1)/0.05 = 20, clipped to V_R
    o2 = cell_guard(inp(1, (1.98, 6.0), (2.0, 0.0), cell=(0.0, 4.0)), S10, 0.05)
    assert o2.u == pytest.approx(0.4, abs=1e-6)


CURVES = [S10, Arc((0.0, 0.0), 5.0, math.radians(200), math.radians(340))]


@settings(max_examples=300, deadline=None)
@given(data=st.data(), n=st.integers(3, 7), k=st.integers(1, 3), ci=st.integers(0, 1),
       ratio=st.floats(0.2, 1.0))
def test_simplified_equals_general_when_VI_ge_VR(data, n, k, ci, ratio):
    """Eq. (3.17)/(4.17): under V_I >= V_R, M_i^± = H_i^±, so both laws give the same command."""
    if not k < n / 2:
        k = 1
    curve = CURVES[ci]
    L = curve.length
    c = sorted(data.draw(st.lists(st.floats(0.0, L), min_size=n, max_size=n)))
    if curve is S10:
        x = (data.draw(st.floats(0.0, 10.0)), data.draw(st.floats(0.01, 8.0)))
    else:
        r = data.draw(st.floats(0.0, 4.99))
        th = data.draw(st.floats(0.0, 2 * math.pi))
        x = (r * math.cos(th), r * math.sin(th))
    for i in range(k, n - k + 2):
        a = inp(i, c, x, k=k, v_r=3.0 * ratio, v_i=3.0, step=0.005)
        g = k_general(a, curve)
        s = k_simplified(a, curve)
        assert g.m_minus == pytest.approx(s.m_minus, abs=1e-9)
        assert g.m_plus == pytest.approx(s.m_plus, abs=1e-9)
        if abs(s.m_minus - s.m_plus) > 1e-9:
            assert g.u == s.u


# ---- necessity, for every interception law of Ch. 3-4 and picket's own (the siege ring's laws
# have theirs in tests/kinds/intercept/test_siege.py): one constructed start, the robots' speed as the knob
INTERCEPT_LAWS = sorted(set(LAWS.names()) - SIEGE_LAWS)
NEC_START = (2.0, 6.0, 10.0, 14.0, 18.0)  # 5 robots on S = [0, 20], ε = 0.5
NEC_X0 = (7.5, 7.0)  # the optimal dash's start, V_I = 4.2


def _nec_case(law, v_r):
    from picket.scenarios.intercept import CurveSpec, IntruderSpec, RegionSpec, RobotsSpec, Scenario
    from picket.scenarios.load import resolve

    k = 1 if law in K1_LAWS else 2
    return resolve(Scenario(
        name="necessity", curve=CurveSpec("segment", points=((0.0, 0.0), (20.0, 0.0))),
        region=RegionSpec("polygon", vertices=((0.0, 0.0), (20.0, 0.0), (20.0, 15.0), (0.0, 15.0))),
        robots=RobotsSpec(n=5, v_max=v_r, eps=0.5, law=law, k=k, start=NEC_START),
        intruders=(IntruderSpec(policy="dash", v_max=4.2, start=NEC_X0),), seed=0, dt=0.02, duration=10.0))


def _premise(sc):
    """(W(t0), whether the law's premise holds): (3.7)/(4.9) for the thesis's laws and the balanced
    law, and for the cell-guard law its condition (C) (picket/geometry.py: cell_condition), which
    implies (3.7)."""
    from launch_scripts.studies.studies import condition_t0
    from picket.geometry import cell_condition

    r, w = sc.robots, condition_t0(sc)
    if r.law in NEEDS_CELL:
        cc = cell_condition(sc.build_curve(), np.asarray(r.start), np.asarray(sc.intruders[0].start),
                            r.v_max / sc.intruders[0].v_max, r.eps, r.v_max, sc.dt)
        return w, bool(cc["holds"]) and w <= r.eps
    return w, w <= r.eps


@pytest.mark.parametrize("law", INTERCEPT_LAWS)
def test_necessity_and_the_premise_for_every_law(law):
    """Thm 3.1/4.1 (necessity) for every law: the same start with the robots at V_R = 0.8 breaks
    the premise (W(t0) = 0.663 > ε for k = 1, 4.046 for k = 2) and the optimal dash escapes, by at
    least W(t0) − ε; at V_R = V_I = 4.2 the premise holds and the same dash is intercepted — though
    at t0 it runs at a point more than ε from the k-th closest robot, so the robots have to move."""
    from launch_scripts.run.engine import run_inprocess
    from picket.geometry import beta

    broken = _nec_case(law, 0.8)
    w, ok = _premise(broken)
    assert not ok and w > broken.robots.eps
    r = run_inprocess(broken)
    cr = r["crossings"][0]
    assert not cr["intercepted"] and cr["margin"] <= broken.robots.eps - w + 1e-6, (w, cr)

    held = _nec_case(law, 4.2)
    w, ok = _premise(held)
    assert ok
    r = run_inprocess(held)
    cr = r["crossings"][0]
    assert len(r["crossings"]) == 1 and cr["intercepted"], cr
    at_t0 = beta(np.asarray(NEC_START), np.asarray([cr["s"]]), held.robots.k, 20.0)[0]
    assert at_t0 > held.robots.eps + 0.5, at_t0
