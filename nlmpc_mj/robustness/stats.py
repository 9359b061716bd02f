"""Uncertainty of sweep results: binomial and bootstrap intervals, paired tests, spread.

Thin wrappers over ``scipy.stats`` that define the project's conventions in one place: 95% two-sided
intervals, Wilson intervals for success rates (no continuity correction), percentile bootstrap with a
fixed seed (so a summary is reproducible), and the exact McNemar test for paired pass/fail outcomes.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
"""Confidence level of every interval in a summary."""
BOOTSTRAP_RESAMPLES = 4000
"""Bootstrap resamples per interval."""
BOOTSTRAP_SEED = 0
"""Seed of the bootstrap resampling: the same results give the same intervals."""
CHAOTIC_CV = 0.5
"""Coefficient of variation of the integrated error across replicates above which a level is flagged."""

Interval = tuple[float, float]


def wilson_interval(successes: int, trials: int, confidence: float = CONFIDENCE) -> Interval:
    """Wilson score interval of a success probability from ``successes`` of ``trials``.

    Returns (nan, nan) for no trials. At 0 of n the lower end is 0, at n of n the upper end is 1.
    """
    if trials <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, {trials}], got {successes}")
    ci = stats.binomtest(int(successes), int(trials)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def bootstrap_interval(
    values: Sequence[float] | np.ndarray,
    statistic: Callable[..., float] = np.median,
    confidence: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Interval:
    """Percentile-bootstrap interval of ``statistic`` (default: the median) of finite ``values``.

    ``statistic`` takes an ``axis`` keyword, as ``np.median`` and ``np.mean`` do.

    Returns (nan, nan) for fewer than two values, and (v, v) when every value is v.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return (math.nan, math.nan)
    if np.all(x == x[0]):
        return (float(x[0]), float(x[0]))
    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():  # a near-degenerate resample distribution is not an error here
        warnings.simplefilter("ignore")
        res = stats.bootstrap(
            (x,),
            lambda s, axis: statistic(s, axis=axis),
            vectorized=True,
            n_resamples=resamples,
            confidence_level=confidence,
            method="percentile",
            rng=rng,
        )
    return (float(res.confidence_interval.low), float(res.confidence_interval.high))


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> float:
    """Exact (binomial) McNemar p-value, two-sided, for paired pass/fail outcomes of two controllers.

    Only the discordant pairs count: a passes and b fails (n_ab), or the reverse (n_ba). Under the null
    hypothesis of equal pass rates n_ab ~ Binomial(n_ab + n_ba, 1/2). No discordant pair gives 1.
    """
    a_arr, b_arr = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a_arr.shape != b_arr.shape:
        raise ValueError("paired outcomes must have the same length")
    n_ab = int(np.sum(a_arr & ~b_arr))
    n_ba = int(np.sum(~a_arr & b_arr))
    if n_ab + n_ba == 0:
        return 1.0
    return float(stats.binomtest(n_ab, n_ab + n_ba, 0.5).pvalue)


def paired_difference_interval(
    a: Sequence[bool], b: Sequence[bool], confidence: float = CONFIDENCE, seed: int = BOOTSTRAP_SEED
) -> tuple[float, Interval]:
    """The difference in pass rate (a minus b) on the same draws, with a paired percentile-bootstrap
    interval (pairs resampled together)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if len(d) == 0:
        return math.nan, (math.nan, math.nan)
    return float(d.mean()), bootstrap_interval(d, np.mean, confidence, seed=seed)


def coefficient_of_variation(values: Sequence[float] | np.ndarray) -> float:
    """Sample standard deviation over the mean of finite ``values`` (nan for fewer than two, or mean 0)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) < 2 or x.mean() == 0:
        return math.nan
    return float(np.std(x, ddof=1) / abs(x.mean()))


def intervals_separate(a: Interval, b: Interval) -> bool:
    """Whether two intervals do not overlap (the only case in which a difference is claimed)."""
    if any(math.isnan(v) for v in (*a, *b)):
        return False
    return a[1] < b[0] or b[1] < a[0]
