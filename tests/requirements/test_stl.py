"""The STL monitor: RTAMT's robustness against independent computations, and the formulas it refuses."""

import numpy as np
import pytest

from nlmpc_mj.requirements.signals import SIGNALS
from nlmpc_mj.requirements.stl import FormulaError, monitor

KNOWN = tuple(s.name for s in SIGNALS)
DT = 0.2
T = np.arange(101) * DT  # 20 s


def samples(**signals):
    return {"t": T, **signals}


def test_always_and_eventually_are_the_min_and_max_of_the_margin_over_their_window():
    rng = np.random.default_rng(0)
    error = rng.uniform(0.0, 0.1, len(T))
    window = (T >= 8 - 1e-9) & (T <= 10 + 1e-9)
    settle = monitor("always[8,10](position_error < 0.05)", KNOWN, DT)
    reach = monitor("eventually[0,20](position_error < 0.05)", KNOWN, DT)
    assert settle.robustness(samples(position_error=error)) == pytest.approx(np.min(0.05 - error[window]), abs=1e-12)
    assert reach.robustness(samples(position_error=error)) == pytest.approx(np.max(0.05 - error), abs=1e-12)
    assert settle.horizon == 10.0 and reach.horizon == 20.0 and settle.signals == ("position_error",)


def test_until_is_the_max_over_the_window_of_the_min_of_the_second_and_the_first_before_it():
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=len(T)), rng.normal(size=len(T))
    m = monitor("(x > 0) until[1,3] (y > 0.5)", KNOWN, DT)

    def until(x, y):  # max over k in [5, 15] samples of min(y_k - 0.5, min over j < k of x_j)
        return max(min(y[k] - 0.5, np.min(x[:k])) for k in range(5, 16))

    assert m.robustness(samples(x=x, y=y)) == pytest.approx(until(x, y), abs=1e-12)
    x, y = np.ones(len(T)), np.zeros(len(T))
    x[5], y[5] = -1.0, 2.0  # the first may fail at the instant the second holds
    assert m.robustness(samples(x=x, y=y)) == pytest.approx(1.0, abs=1e-12) == until(x, y)
    assert m.horizon == 3.0


def test_a_nested_formula_reads_the_sum_of_its_bounds_and_evaluating_twice_gives_the_same():
    m = monitor("always[0,5](eventually[0,2](abs(heading_error) < 0.1))", KNOWN, DT)
    heading = np.sin(T)
    first = m.robustness(samples(heading_error=heading))
    inner = [max(0.1 - abs(heading[j]) for j in range(k, k + 11)) for k in range(0, 26)]
    assert first == pytest.approx(min(inner), abs=1e-12)
    assert m.robustness(samples(heading_error=heading)) == first and m.horizon == 7.0


@pytest.mark.parametrize(
    ("formula", "problem"),
    [
        ("always[0,1](speed < 1)", "unknown signal 'speed'; valid signals: t, x, y"),
        ("always[0,1](x < ", "does not parse"),
        ("always[0,0.3](x < 1)", "the bound 0.3 s is not a whole number of the monitor's samples (every 0.2 s)"),
    ],
)
def test_a_bad_formula_is_one_line_naming_the_problem(formula, problem):
    with pytest.raises(FormulaError) as info:
        monitor(formula, KNOWN, DT)
    assert problem in str(info.value) and "\n" not in str(info.value)
