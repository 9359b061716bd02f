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


def random_formula(rng, depth=0):
    """A random formula over x and y: predicates, connectives, arithmetic, bounded and unbounded temporal nodes."""
    if depth >= 3 or rng.random() < 0.25:
        term = rng.choice(["x", "y", "abs(x)", "x + y", "2 * y", "x - y"])
        op = rng.choice(["<", "<=", ">", ">=", "==", "!=="])
        return f"({term} {op} {rng.normal():.3f})"
    a, b = sorted(int(v) for v in rng.integers(0, 6, 2))
    kind = rng.integers(0, 10)
    f = random_formula(rng, depth + 1)
    if kind == 0:
        return f"not {f}"
    if kind == 1:
        return f"({f} and {random_formula(rng, depth + 1)})"
    if kind == 2:
        return f"({f} or {random_formula(rng, depth + 1)})"
    if kind == 3:
        return f"({f} -> {random_formula(rng, depth + 1)})"
    if kind == 4:
        return f"always[{a * DT:g},{b * DT:g}]({f})"
    if kind == 5:
        return f"eventually[{a * DT:g},{b * DT:g}]({f})"
    if kind == 6:
        return f"({f} until[{a * DT:g},{b * DT:g}] {random_formula(rng, depth + 1)})"
    if kind == 7:
        return f"always({f})"
    if kind == 8:
        return f"eventually({f})"
    return f"({f} until {random_formula(rng, depth + 1)})"


def test_the_numpy_evaluation_is_rtamts_on_random_formulas_and_signals():
    """RTAMT's own interpreter is the reference: 300 random formulas, each on random signals of 40 samples
    (the windows run past the end, where both pad the same way; the loader refuses an unbounded operator over
    an operand that reads ahead, whose value is the padding's)."""
    rng = np.random.default_rng(2)
    t = np.arange(40) * DT
    formulas = []
    while len(formulas) < 300:
        formula = random_formula(rng)
        try:
            m = monitor(formula, ("x", "y"), DT)
        except FormulaError as exc:  # an unbounded operator over a bounded one: refused (the next test)
            assert "without bounds" in str(exc)
            continue
        data = {"t": t, "x": rng.normal(size=len(t)), "y": rng.normal(size=len(t))}
        assert m._fast, formula
        fast, reference = m.robustness(data), m.interpreted(data)
        assert fast == pytest.approx(reference, abs=1e-12) or fast == reference, formula
        formulas.append(formula)
    text = " ".join(formulas)
    assert all(op in text for op in ("always[", "eventually[", "until[", "always(", "eventually(", " until ", "not "))


def test_a_past_time_operator_is_evaluated_by_rtamts_interpreter():
    m = monitor("always[1,2](once[0,1](x > 0))", ("x",), DT)
    x = np.sin(T)
    assert not m._fast
    assert m.robustness(samples(x=x)) == m.interpreted(samples(x=x))


def test_an_unbounded_operator_over_an_operand_that_reads_ahead_is_refused():
    """always(eventually[1,2](x > 0)) reads 2 s past the end at the last samples: -inf for any run (RTAMT too)."""
    with pytest.raises(FormulaError, match="'always' without bounds reads its operand to the end of the run"):
        monitor("always(eventually[1,2](x > 0))", KNOWN, DT)
    assert monitor("eventually[0,2](always(x > 0))", KNOWN, DT).horizon == 2.0  # bounded over unbounded: fine
