"""The two-sample tests of isoplan diff on samples with a known shift (docs/diff.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isoplan.runner.diff.stats import (
    brown_forsythe,
    classify,
    compare_samples,
    fisher_rates,
    holm,
    mann_whitney,
    welch,
)
from isoplan.spec.errors import UsageError


def _welch_naive(a: np.ndarray, b: np.ndarray) -> float:
    """Welch's t statistic written out (Welch 1947), as an independent check."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    return float((a.mean() - b.mean()) / math.sqrt(va + vb))


def test_welch_detects_a_known_shift_and_matches_the_formula() -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(0.010, 0.002, 30)
    b = rng.normal(0.013, 0.002, 30)
    res = welch(a, b)
    assert res.p_value < 1e-4
    assert res.statistic == pytest.approx(_welch_naive(a, b), rel=1e-12)


def test_same_distribution_is_rarely_significant() -> None:
    rng = np.random.default_rng(2)
    p = [welch(rng.normal(0, 1, 20), rng.normal(0, 1, 20)).p_value for _ in range(200)]
    share = np.mean(np.array(p) < 0.05)
    assert 0.01 <= share <= 0.10  # about alpha: the test is calibrated


def test_mann_whitney_on_skewed_samples() -> None:
    rng = np.random.default_rng(3)
    a = rng.exponential(0.01, 25)
    b = rng.exponential(0.01, 25) + 0.01
    assert mann_whitney(a, b).p_value < 0.01
    assert compare_samples("location", a, b, method="mannwhitney").test == "mannwhitney"


def test_fisher_exact_on_rates_matches_the_hypergeometric_sum() -> None:
    a = np.array([1.0] * 10)
    b = np.array([1.0] * 3 + [0.0] * 7)
    res = fisher_rates(a, b)
    # two-sided p by hand: tables at least as extreme as 10/10 vs 3/10 with 13 successes
    total = math.comb(20, 13)
    probs = {k: math.comb(10, k) * math.comb(10, 13 - k) / total for k in range(3, 11)}
    observed = probs[10]
    expected = sum(p for p in probs.values() if p <= observed * (1 + 1e-7))
    assert res.p_value == pytest.approx(expected, rel=1e-9)
    assert res.p_value < 0.01


def test_brown_forsythe_detects_a_wider_spread_not_a_shift() -> None:
    rng = np.random.default_rng(4)
    a = rng.normal(0.0, 0.002, 30)
    b = rng.normal(0.0, 0.006, 30)
    res = brown_forsythe(a, b)
    assert res.p_value < 0.01
    # by hand: one-way ANOVA F of the absolute deviations from each group's median
    za, zb = np.abs(a - np.median(a)), np.abs(b - np.median(b))
    z = np.concatenate([za, zb])
    between = za.size * (za.mean() - z.mean()) ** 2 + zb.size * (zb.mean() - z.mean()) ** 2
    within = ((za - za.mean()) ** 2).sum() + ((zb - zb.mean()) ** 2).sum()
    assert res.statistic == pytest.approx(between / (within / (z.size - 2)), rel=1e-10)
    assert brown_forsythe(a, a + 0.05).p_value == pytest.approx(1.0)


def test_classify_by_samples_unit_and_name() -> None:
    assert classify("success_rate", "1", [1, 0, 1], [1, 1]) == "rate"
    assert classify("contact_count", "1", [0, 2], [1, 3]) == "location"
    assert classify("contact_count", "1", [0, 0], [1, 0]) == "location"  # a count, not a rate
    assert classify("features_found", "1", [1.0, 0.8], [1.0, 1.0]) == "location"
    assert classify("R_p", "m", [0.1, 0.2], [0.1, 0.3]) == "spread"
    assert classify("RT_p", "m", [0.1], [0.2]) == "spread"
    assert classify("A_p", "m", [0.1, 0.2], [0.1, 0.3]) == "location"


def test_too_few_samples_give_no_test() -> None:
    assert compare_samples("location", [0.1], [0.2, 0.3]) is None
    assert compare_samples("rate", [], [1.0]) is None
    assert compare_samples("spread", [0.1, 0.2], [0.1, 0.5, 0.9]) is None  # needs 3 a side
    assert compare_samples("location", [0.1, math.nan, None], [0.2, 0.3]) is None  # type: ignore[list-item]


def test_constant_samples() -> None:
    assert compare_samples("location", [0.1, 0.1], [0.1, 0.1]).p_value == 1.0
    assert compare_samples("location", [0.1, 0.1], [0.2, 0.2]).p_value == 0.0


def test_unknown_location_method_is_a_usage_error() -> None:
    with pytest.raises(UsageError, match="welch"):
        compare_samples("location", [1.0, 2.0], [1.0, 3.0], method="anova")  # type: ignore[arg-type]


def test_holm_matches_a_naive_step_down() -> None:
    p = [0.01, 0.04, None, 0.03, 0.005]
    got = holm(p)
    finite = sorted((v, i) for i, v in enumerate(p) if v is not None)
    m = len(finite)
    want: dict[int, float] = {}
    prev = 0.0
    for rank, (v, i) in enumerate(finite):
        prev = max(prev, min(1.0, (m - rank) * v))
        want[i] = prev
    assert got[2] is None
    for i, v in want.items():
        assert got[i] == pytest.approx(v)
    assert got[4] == pytest.approx(0.02) and got[0] == pytest.approx(0.03)
