"""picket/stats.py: intervals and tests give the published values on published data."""

import math

import pytest

from picket import stats


def test_rate_intervals_known_values():
    # 0 of 10: Wilson upper 0.2775, Clopper–Pearson upper 1 − 0.025^(1/10) = 0.3085
    assert stats.wilson(0, 10)[0] == 0.0
    assert stats.wilson(0, 10)[1] == pytest.approx(0.27753, abs=1e-5)
    assert stats.clopper_pearson(0, 10)[1] == pytest.approx(1 - 0.025 ** 0.1, abs=1e-9)
    # 63 of 100: Wilson (0.5322, 0.7182), the shipped Table 7.1 headline's interval
    lo, hi = stats.wilson(63, 100)
    assert (round(lo, 4), round(hi, 4)) == (0.5322, 0.7182)
    assert all(math.isnan(v) for v in stats.wilson(0, 0))


def test_mean_interval_is_student_t():
    m, half = stats.mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0
    assert half == pytest.approx(4.302653 / math.sqrt(3), abs=1e-6)  # t(0.975, 2) · s/√n, s = 1
    # 2.2x the normal approximation at 3 seeds
    assert half / (1.96 / math.sqrt(3)) == pytest.approx(2.195, abs=1e-3)
    assert math.isnan(stats.mean_ci([5.0])[1])


def test_unpaired_rate_difference_newcombe_hybrid_score():
    # Perondi et al. 2004 (Fagerland, Lydersen & Laake, "Statistical analysis of contingency
    # tables", ch. 4): 7/34 against 1/34, difference 0.1765 (0.0189 to 0.3404)
    d = stats.rate_diff(7, 34, 1, 34)
    assert (round(d.est, 4), round(d.lo, 4), round(d.hi, 4)) == (0.1765, 0.0189, 0.3404)
    assert d.shown == 1 and not d.paired
    # Newcombe 1998, example: 56/70 against 48/80: 0.2000 (0.0524 to 0.3339)
    d = stats.rate_diff(56, 70, 48, 80)
    assert (round(d.lo, 4), round(d.hi, 4)) == (0.0524, 0.3339)


def test_paired_rate_difference_newcombe_and_mcnemar():
    # Cavo et al. 2012 (the same book, ch. 8): the paired table [[59, 6], [16, 80]]:
    # difference −0.0621 (−0.1186 to −0.0046)
    a, b = [], []
    for (x, y), count in {(True, True): 59, (True, False): 6, (False, True): 16, (False, False): 80}.items():
        a += [x] * count
        b += [y] * count
    d = stats.rate_diff_paired(a, b)
    assert (round(d.est, 4), round(d.lo, 4), round(d.hi, 4)) == (-0.0621, -0.1186, -0.0046)
    assert d.shown == -1 and d.paired and d.n == (161,)
    # McNemar exact: 6 against 16 discordant pairs, two-sided binomial
    p = 2 * sum(math.comb(22, i) for i in range(7)) / 2 ** 22
    assert d.p == pytest.approx(p, rel=1e-9)
    # identical arms: nothing shown, p = 1
    same = stats.rate_diff_paired([True, False, True], [True, False, True])
    assert same.est == 0 and same.shown == 0 and same.p == 1.0


def test_mean_differences():
    a = [1.0, 2.0, 3.0, 4.0]
    b = [0.5, 1.7, 2.2, 3.9]
    d = stats.mean_diff(a, b, paired=True)
    diffs = [x - y for x, y in zip(a, b)]
    m = sum(diffs) / 4
    s = math.sqrt(sum((x - m) ** 2 for x in diffs) / 3)
    half = 3.182446 * s / 2  # t(0.975, 3) · s/√4
    assert d.est == pytest.approx(m) and d.lo == pytest.approx(m - half, abs=1e-5)
    assert d.hi == pytest.approx(m + half, abs=1e-5)
    w = stats.mean_diff([1.0, 2.0, 3.0], [4.0, 5.0, 6.0, 7.0], paired=False)
    assert w.est == pytest.approx(-3.5) and w.shown == -1 and w.test == "welch t"
    e = stats.mean_diff([2.0, 3.0, 5.0], [1.0, 2.0, 4.0], paired=True)  # every pair differs by 1: exact
    assert (e.est, e.lo, e.hi, e.test) == (1.0, 1.0, 1.0, "same in every pair") and e.shown == 1


def test_law_against_law_is_paired_on_the_shared_seeds():
    """launch_scripts.studies.studies.paired_escapes rebuilds the pairs from the escaped seeds: 16 escapes of
    100 in B only (the cell-guard row of docs/results/intercept.md) is McNemar p = 2·0.5^16."""
    from launch_scripts.studies.studies import compare_table, paired_escapes

    a = {"runs": 100, "escaped_seeds": []}
    b = {"runs": 100, "escaped_seeds": list(range(3, 35, 2))}
    d = paired_escapes(a, b)
    assert d.est == pytest.approx(-0.16) and d.p == pytest.approx(2 * 0.5 ** 16) and d.shown == -1
    same = {"tag": "t", "curve": "c", "k": 1, "policy": "dash", "runs": 10, "escapes": 2}
    md = compare_table([{**same, "law": "eps_simplified", "escaped_seeds": [1, 2]},
                        {**same, "law": "balanced", "escaped_seeds": [1, 2]}])
    assert "balanced − eps_simplified" in md and "no difference shown" in md
