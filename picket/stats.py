"""Intervals and tests for the studies and the experiment runner, on scipy.stats.

Every interval is two-sided at ``CONF`` (95 %). Rates: Wilson score (default) or Clopper–Pearson
(exact), both from ``scipy.stats.binomtest``. Means: Student t with n − 1 degrees of freedom.
Differences between two arms:

- rates, unpaired: Newcombe's hybrid score interval (his method 10, built from the two Wilson
  intervals), with Fisher's exact test;
- rates, paired (the arms share seeds): Newcombe's square-and-add interval for paired data (his
  method 10 of the paired paper, with the φ correction), with McNemar's exact test (a binomial
  test on the discordant pairs);
- means: Welch's t interval (unpaired) or the paired t interval of the differences.

A difference is *shown* only when its interval excludes 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

CONF = 0.95
NAN = math.nan


def rate_ci(k: int, n: int, method: str = "wilson", conf: float = CONF) -> tuple[float, float]:
    """Interval of the proportion k/n: ``method`` "wilson" (score) or "exact" (Clopper–Pearson);
    (nan, nan) when n = 0."""
    if n == 0:
        return (NAN, NAN)
    from scipy.stats import binomtest  # noqa: PLC0415 - scipy.stats takes ~0.8 s to import

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=conf, method=method)
    return (float(ci.low), float(ci.high))


def wilson(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of k/n (nan, nan for n = 0)."""
    return rate_ci(k, n, "wilson")


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """The 95 % Clopper–Pearson (exact) interval of k/n (nan, nan for n = 0)."""
    return rate_ci(k, n, "exact")


def t_half_width(xs: Sequence[float], conf: float = CONF) -> float:
    """Half-width of the Student t interval of the mean of ``xs`` (nan when n < 2)."""
    n = len(xs)
    if n < 2:
        return NAN
    from scipy.stats import t  # noqa: PLC0415 - scipy.stats takes ~0.8 s to import

    m = sum(xs) / n
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1))
    return float(t.ppf(0.5 + conf / 2, n - 1)) * sd / math.sqrt(n)


def mean_ci(xs: Sequence[float]) -> tuple[float, float]:
    """(mean, half-width of its 95 % Student t interval); (nan, nan) for no data, half nan for n = 1."""
    if not xs:
        return (NAN, NAN)
    return (sum(xs) / len(xs), t_half_width(xs))


@dataclass(frozen=True)
class Diff:
    """A − B with its interval and the p-value of the matching test; ``paired`` when the arms were
    matched by seed. ``n`` is the number of pairs (paired) or (n_A, n_B)."""

    est: float
    lo: float
    hi: float
    p: float
    paired: bool
    n: tuple[int, ...]
    test: str

    @property
    def shown(self) -> int:
        """+1 when A − B > 0 is shown (the interval lies above 0), −1 when below, 0 otherwise."""
        if self.lo != self.lo or self.hi != self.hi:
            return 0
        return 1 if self.lo > 0 else -1 if self.hi < 0 else 0


def _wilson_parts(k: int, n: int) -> tuple[float, float, float]:
    p = k / n
    lo, hi = wilson(k, n)
    return p, lo, hi


def rate_diff(ka: int, na: int, kb: int, nb: int) -> Diff:
    """Unpaired difference of two rates: Newcombe's hybrid score interval and Fisher's exact test."""
    if na == 0 or nb == 0:
        return Diff(NAN, NAN, NAN, NAN, False, (na, nb), "fisher")
    from scipy.stats import fisher_exact  # noqa: PLC0415 - scipy.stats takes ~0.8 s to import

    p1, l1, u1 = _wilson_parts(ka, na)
    p2, l2, u2 = _wilson_parts(kb, nb)
    d = p1 - p2
    lo = d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2)
    hi = d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)
    p = float(fisher_exact([[ka, na - ka], [kb, nb - kb]]).pvalue)
    return Diff(d, max(-1.0, lo), min(1.0, hi), p, False, (na, nb), "fisher")


def rate_diff_paired(a: Sequence[bool], b: Sequence[bool]) -> Diff:
    """Paired difference of two rates (the same seeds in both arms, in the same order):
    Newcombe's square-and-add interval for paired proportions, McNemar's exact test."""
    if len(a) != len(b):
        raise ValueError("paired arms must have the same length")
    n = len(a)
    if n == 0:
        return Diff(NAN, NAN, NAN, NAN, True, (0,), "mcnemar")
    from scipy.stats import binomtest  # noqa: PLC0415 - scipy.stats takes ~0.8 s to import

    r = sum(1 for x, y in zip(a, b) if x and y)  # both
    s = sum(1 for x, y in zip(a, b) if x and not y)  # A only
    t = sum(1 for x, y in zip(a, b) if y and not x)  # B only
    u = n - r - s - t
    p1, l1, u1 = _wilson_parts(r + s, n)
    p2, l2, u2 = _wilson_parts(r + t, n)
    phi = 0.0
    prod = (r + s) * (t + u) * (r + t) * (s + u)
    if prod > 0:
        num = r * u - s * t
        c = num - n / 2 if num > n / 2 else 0.0 if num >= 0 else num
        phi = c / math.sqrt(prod)
    d = p1 - p2
    lo = d - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    hi = d + math.sqrt(max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1) + (u1 - p1) ** 2))
    p = float(binomtest(s, s + t, 0.5).pvalue) if s + t else 1.0
    return Diff(d, max(-1.0, lo), min(1.0, hi), p, True, (n,), "mcnemar")


def mean_diff(a: Sequence[float], b: Sequence[float], paired: bool) -> Diff:
    """Difference of two means: the paired t interval of the differences (``paired``), else Welch's."""
    from scipy.stats import ttest_ind, ttest_rel  # noqa: PLC0415 - scipy.stats takes ~0.8 s to import

    if paired:
        if len(a) != len(b):
            raise ValueError("paired arms must have the same length")
        if len(a) < 2:
            return Diff(NAN, NAN, NAN, NAN, True, (len(a),), "paired t")
        d = [x - y for x, y in zip(a, b)]
        if all(v == d[0] for v in d):  # no spread: the difference is exact, no test is needed
            return Diff(d[0], d[0], d[0], 0.0 if d[0] else 1.0, True, (len(a),), "same in every pair")
        res = ttest_rel(a, b)
        ci = res.confidence_interval(CONF)
        return Diff(sum(d) / len(d), float(ci.low), float(ci.high), float(res.pvalue), True, (len(a),), "paired t")
    if len(a) < 2 or len(b) < 2:
        return Diff(NAN, NAN, NAN, NAN, False, (len(a), len(b)), "welch t")
    res = ttest_ind(a, b, equal_var=False)
    ci = res.confidence_interval(CONF)
    est = sum(a) / len(a) - sum(b) / len(b)
    return Diff(est, float(ci.low), float(ci.high), float(res.pvalue), False, (len(a), len(b)), "welch t")


# ---- a loss trace (a 0/1 sequence, 1 = lost), e.g. a radio link's (docs/radio.md)
def bursts(seq: Sequence[int]) -> list[int]:
    """Lengths of the runs of consecutive losses, in order. ``bursts([0,1,1,0,1]) == [2, 1]``."""
    out, n = [], 0
    for x in seq:
        if x:
            n += 1
        elif n:
            out.append(n)
            n = 0
    return out + ([n] if n else [])


def gilbert_fit(seq: Sequence[int]) -> tuple[float, float]:
    """The Gilbert model (loss 0 in the good state, 1 in the bad: comms/faults.py ``burst`` with
    loss_good = 0, loss_bad = 1) fitted to a trace by its transition counts: (P(good -> bad),
    P(bad -> good)) = (#01 / #0·, #10 / #1·) over consecutive pairs; nan where a state never
    occurs. Independent loss p gives about (p, 1 - p)."""
    c = {(a, b): 0 for a in (0, 1) for b in (0, 1)}
    for a, b in zip(seq, seq[1:]):
        c[(int(a), int(b))] += 1
    g, b_ = c[(0, 0)] + c[(0, 1)], c[(1, 0)] + c[(1, 1)]
    return (c[(0, 1)] / g if g else float("nan"), c[(1, 0)] / b_ if b_ else float("nan"))
