"""Intervals and tests against known cases: closed forms, hand computations and large-sample theory."""

import math

import numpy as np
import pytest

from nlmpc_mj.robustness.stats import (
    bootstrap_interval,
    coefficient_of_variation,
    intervals_separate,
    mcnemar_exact,
    paired_difference_interval,
    wilson_interval,
)

Z = 1.959963984540054  # the standard normal's 97.5% quantile


def test_wilson_interval_at_0_and_n_of_10():
    """At 0 of n the interval is [0, z^2 / (n + z^2)]; at n of n its mirror image."""
    assert wilson_interval(0, 10) == pytest.approx((0.0, Z**2 / (10 + Z**2)))
    assert wilson_interval(0, 10)[1] == pytest.approx(0.27753, abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + Z**2), 1.0))


def test_wilson_interval_of_7_of_20_by_hand():
    """(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n) with p = 0.35, n = 20: [0.1812, 0.5671]."""
    lo, hi = wilson_interval(7, 20)
    assert lo == pytest.approx(0.18119, abs=2e-5) and hi == pytest.approx(0.56715, abs=2e-5)
    assert math.isnan(wilson_interval(0, 0)[0])
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


def test_bootstrap_interval_of_the_median_matches_large_sample_theory():
    """For n normal values the median's standard error is sqrt(pi/2) sigma / sqrt(n): the 95% interval is
    about 2 z 1.2533 sigma / sqrt(n) wide and contains the true median."""
    x = np.random.default_rng(5).normal(3.0, 2.0, 2000)
    lo, hi = bootstrap_interval(x)
    width = 2 * Z * math.sqrt(math.pi / 2) * 2.0 / math.sqrt(2000)
    assert lo < 3.0 < hi and hi - lo == pytest.approx(width, rel=0.25)
    assert bootstrap_interval(x) == (lo, hi)  # fixed seed: the same summary every time


def test_bootstrap_interval_degenerate_cases():
    assert bootstrap_interval([0.2, 0.2, 0.2]) == (0.2, 0.2)
    assert all(math.isnan(v) for v in bootstrap_interval([1.0]))
    assert all(math.isnan(v) for v in bootstrap_interval([1.0, float("nan")]))
    lo, hi = bootstrap_interval([1.0, 2.0, 3.0, 4.0, 100.0])
    assert 1.0 <= lo <= 3.0 <= hi <= 100.0


def test_exact_mcnemar_against_the_binomial_distribution():
    """6 discordant pairs all one way: p = 2 * 0.5^6; 1 and 5: p = 2 * (1 + 6) / 64."""
    a = [True] * 6 + [True] * 4 + [False] * 2
    b = [False] * 6 + [True] * 4 + [False] * 2
    assert mcnemar_exact(a, b) == pytest.approx(2 * 0.5**6)
    a = [True] * 5 + [False]
    b = [False] * 5 + [True]
    assert mcnemar_exact(a, b) == pytest.approx(2 * 7 / 64)
    assert mcnemar_exact([True, False], [True, False]) == 1.0
    with pytest.raises(ValueError):
        mcnemar_exact([True], [True, False])


def test_paired_difference_interval_and_separation():
    a = [True, True, True, False] * 50
    b = [True, False, True, False] * 50
    diff, (lo, hi) = paired_difference_interval(a, b)
    assert diff == 0.25 and lo < 0.25 < hi and lo > 0.15 and hi < 0.35
    same, interval = paired_difference_interval(a, a)
    assert same == 0.0 and interval == (0.0, 0.0)
    assert intervals_separate((0.1, 0.2), (0.3, 0.4)) and not intervals_separate((0.1, 0.35), (0.3, 0.4))
    assert not intervals_separate((float("nan"), 1.0), (2.0, 3.0))


def test_coefficient_of_variation():
    assert coefficient_of_variation([1.0, 2.0, 3.0]) == pytest.approx(1.0 / 2.0)
    assert math.isnan(coefficient_of_variation([1.0]))
