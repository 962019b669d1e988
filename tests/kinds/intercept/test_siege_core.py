"""The siege ring of Ch. 5–6: pure geometry and laws, exact numbers (no Zenoh, no Rerun)."""

import math

import numpy as np
import pytest

from agents.intercept.laws import InterceptInput, eps_simplified
from agents.intercept.siege import SiegeInput, siege_general, siege_simplified
from picket.siege import ETA_MODES, Ring, eta, h_numbers, max_h, ring_threat, w_rises

R10 = Ring((0.0, 0.0), 10.0 / math.pi, 0.0)  # halves of length L = 10 m


def test_ring_coordinates():
    assert R10.L == pytest.approx(10.0) and R10.circumference == pytest.approx(20.0)
    assert R10.coord(R10.point(3.0)) == pytest.approx(3.0)
    assert R10.coord(R10.point(17.5)) == pytest.approx(17.5)
    assert np.allclose(R10.point(0.0), [10 / math.pi, 0.0]) and np.allclose(R10.point(10.0), [-10 / math.pi, 0.0])
    assert R10.dist(1.0, 19.0) == pytest.approx(2.0) and R10.dist(4.0, 14.0) == pytest.approx(10.0)
    # S2 runs from P2 back to P1, anticlockwise: half coordinate 0 at P2
    assert np.allclose(R10.half(2).point(0.0), R10.point(10.0)) and np.allclose(R10.half(2).point(2.5), R10.point(12.5))
    tau = R10.exit_fraction(np.array([0.0, 0.0]), np.array([2 * 10 / math.pi, 0.0]))
    assert tau == pytest.approx(0.5) and R10.exit_fraction(np.zeros(2), np.array([1.0, 0.0])) is None


def test_eta_thesis_and_nearest_exact():
    """(6.7)–(6.9): ψ_k = 1 − α_k/D_R, η = Σ ψ_k α_k / m; nearest = min α_k."""
    p = np.array([[0.0, 0.0]])
    x = np.array([[1.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    assert eta(x, p, "thesis", 20.0)[0] == pytest.approx((0.95 * 1 + 0.5 * 10 + 0.5 * 10) / 3)  # 3.65
    assert eta(x, p, "nearest", 20.0)[0] == pytest.approx(1.0)
    # one intruder: nearest is α; the thesis's η is α(1 − α/D_R), not α (Ch. 6 does not reduce to Ch. 5)
    assert eta(x[:1], p, "nearest", 20.0)[0] == 1.0 and eta(x[:1], p, "thesis", 20.0)[0] == pytest.approx(0.95)
    # ψ·α is not monotone: an intruder a diameter away weighs 0, like one standing at P
    assert eta(np.array([[20.0, 0.0]]), p, "thesis", 20.0)[0] == 0.0


def test_eta_half_is_the_thesis_mean_with_psi_one_half():
    """``half``: (6.9) with ψ_k ≡ 1/2, Σ α_k / (2m): monotone in every α_k (for one intruder α/2);
    an unknown mode is refused by η and by the law's input."""
    p = np.array([[0.0, 0.0]])
    x = np.array([[1.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    assert eta(x, p, "half", 20.0)[0] == pytest.approx((1.0 + 10.0 + 10.0) / 6)  # 3.5
    assert eta(x[:1], p, "half", 20.0)[0] == 0.5
    assert eta(np.array([[20.0, 0.0]]), p, "half", 20.0)[0] == 10.0  # where (6.9) gives 0
    with pytest.raises(ValueError, match="unknown eta mode"):
        eta(x, p, "mean", 20.0)
    with pytest.raises(ValueError, match="unknown eta mode"):
        SiegeInput(1, 10, 5, {1: 1.0}, ((0.0, 0.0),), 3.0, 4.2, "mean")


def test_w_rises_exact_series():
    """The proofs' claim ((3.11)/(5.14)): W never rises. On an exact series (NaN: not evaluated,
    skipped as the world's running count skips it): three rises, at indices 2, 5 and 7."""
    w = [1.0, 0.5, 0.75, 0.75, math.nan, 1.0, 0.25, 0.375]
    r = w_rises(w)
    assert (r.rises, r.first, r.largest, r.total) == (3, 2, 0.25, 0.625)
    assert r.climb == 0.5  # 1.0 at index 5, after the low 0.5 at index 1
    flat = w_rises([2.0, 1.0, 1.0 + 1e-12, math.nan, 0.5])  # a rise within the tolerance is no rise
    assert (flat.rises, flat.first, flat.largest, flat.total) == (0, None, 0.0, 0.0)
    assert flat.climb == pytest.approx(1e-12, abs=1e-15)
    assert w_rises([]).rises == 0 and w_rises([math.nan, math.nan]).climb == 0.0


def test_h_numbers_exact():
    """(5.16)–(5.19): half-gaps and the half's ends, minus g(D)·V_R/V_I."""
    r = 3.0 / 4.2
    x = np.array([[0.0, 0.0]])  # at the centre: α = radius to every point of S
    rad = 10.0 / math.pi
    cs = [2.0, 5.0, 8.0]
    hm, hp, dm, dp = h_numbers(R10, 1, cs, 1, x, r, "nearest", 20.0)
    assert (dm, dp) == (3.5, 6.5) and hm == pytest.approx(1.5 - rad * r) and hp == pytest.approx(1.5 - rad * r)
    hm, hp, dm, dp = h_numbers(R10, 1, cs, 0, x, r, "nearest", 20.0)  # robot 1: to P1
    assert (dm, dp) == (0.0, 3.5) and hm == pytest.approx(2.0 - rad * r) and hp == pytest.approx(1.5 - rad * r)
    hm, hp, dm, dp = h_numbers(R10, 2, cs, 2, x, r, "nearest", 20.0)  # last robot of S2: to P1 (L − c)
    assert dp == 10.0 and hp == pytest.approx(2.0 - rad * r)
    s = [2.0, 5.0, 8.0, 12.0, 15.0, 18.0]
    assert max_h(R10, s, 3, x, r, "nearest", 20.0) == pytest.approx(2.0 - rad * r)


def test_one_intruder_nearest_is_the_eps_law_on_each_half():
    rng = np.random.default_rng(5)
    for _ in range(200):
        s1 = np.sort(rng.uniform(0, 10, 4))
        s2 = np.sort(rng.uniform(10, 20, 4))
        s = np.concatenate([s1, s2])
        x = rng.uniform(-2.5, 2.5, 2)
        for i in range(1, 9):
            h = 1 if i <= 4 else 2
            half = R10.half(h)
            off = 0.0 if h == 1 else 10.0
            lo = 1 if h == 1 else 5
            c = {j: float(s[j - 1]) for j in (i - 1, i, i + 1) if lo <= j <= lo + 3}
            a = siege_simplified(SiegeInput(i, 8, 4, c, (tuple(x),), 3.0, 4.2, "nearest"), R10)
            b = eps_simplified(InterceptInput(i - lo + 1, 4, 1, {j - lo + 1: v - off for j, v in c.items()},
                                              tuple(x), 3.0, 4.2), half)
            assert (a.u, a.m_minus, a.m_plus) == pytest.approx((b.u, b.m_minus, b.m_plus))


@pytest.mark.parametrize("mode", ETA_MODES)
def test_general_law_equals_simplified_under_assumption_5_1(mode):
    """Under V_I ≥ V_R the sup of (5.8)/(6.12) sits at the half-cell's far end, for α and for η
    (both 1-Lipschitz along S when α_k ≤ D_R = 2r): M = H, the same command."""
    rng = np.random.default_rng(7)
    for _ in range(60):
        s = np.concatenate([np.sort(rng.uniform(0, 10, 5)), np.sort(rng.uniform(10, 20, 5))])
        x = tuple(map(tuple, rng.uniform(-2.0, 2.0, (rng.integers(1, 4), 2))))
        for i in range(1, 11):
            c = {j: float(s[j - 1]) for j in (i - 1, i, i + 1) if 1 <= j <= 10}
            inp = SiegeInput(i, 10, 5, c, x, 3.0, 4.5, mode, 2 * R10.radius, sup_step=0.001)
            g, h = siege_general(inp, R10), siege_simplified(inp, R10)
            assert g.m_minus == pytest.approx(h.m_minus, abs=1e-9) and g.m_plus == pytest.approx(h.m_plus, abs=1e-9)


def test_s2_sign_physical_and_literal():
    """An S2 robot whose "−" half-cell (towards P2) is the dangerous one moves towards P2 (ṡ < 0)
    with the physical reading; the literal (5.21) on σ sends it the other way."""
    x = ((float(R10.point(10.5)[0]) * 0.9, float(R10.point(10.5)[1]) * 0.9),)  # near the ring just past P2
    c = {6: 14.0, 7: 17.0}
    phys = siege_simplified(SiegeInput(6, 10, 5, c, x, 3.0, 4.2), R10)
    lit = siege_simplified(SiegeInput(6, 10, 5, c, x, 3.0, 4.2, s2_sign="literal"), R10)
    assert phys.m_minus > phys.m_plus and phys.u == -3.0 and lit.u == 3.0
    # S1 is unaffected by the reading
    c1 = {1: 1.0, 2: 4.0}
    assert siege_simplified(SiegeInput(1, 10, 5, c1, x, 3.0, 4.2, s2_sign="literal"), R10).u == \
        siege_simplified(SiegeInput(1, 10, 5, c1, x, 3.0, 4.2), R10).u


@pytest.mark.parametrize("mode", ETA_MODES)
def test_ring_threat_within_halves_is_max_h(mode):
    """(5.22) and (5.10) agree under V_I ≥ V_R: the sup over each half is the largest H."""
    rng = np.random.default_rng(11)
    for _ in range(40):
        s = np.concatenate([np.sort(rng.uniform(0, 10, 5)), np.sort(rng.uniform(10, 20, 5))])
        x = rng.uniform(-2.0, 2.0, (2, 2))
        w, _ = ring_threat(R10, s, 5, x, 3.0 / 4.5, mode, 2 * R10.radius, step=0.001)
        assert w == pytest.approx(max_h(R10, s, 5, x, 3.0 / 4.5, mode, 2 * R10.radius), abs=1e-9)
        # the whole-ring closest robot is never farther than the own-half one
        assert ring_threat(R10, s, 5, x, 3.0 / 4.5, mode, 2 * R10.radius, 0.01, within_half=False)[0] <= w + 1e-9
