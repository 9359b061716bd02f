"""A run's verdict: the pass rule as a requirement (the same verdict as before), formulas, and completion."""

import math

import pytest

from nlmpc_mj.requirements.verdict import PASS, outcome, pass_robustness, requirement_names


def metrics(status="completed", error=0.01, tipped=False, **requirements):
    return {
        "status": status,
        "final_position_error": error,
        "tipped": tipped,
        "requirements": {k: {"robustness": v, "satisfied": v >= 0} for k, v in requirements.items()},
    }


@pytest.mark.parametrize(
    ("m", "passed", "robustness"),
    [
        (metrics(error=0.01), True, 0.04),
        (metrics(error=0.05), True, 0.0),  # at the bound: passes, as the rule always did
        (metrics(error=0.06), False, -0.01),
        (metrics(status="failed", error=0.0, tipped=True), False, -math.inf),
        (metrics(status="error", error=float("nan")), False, -math.inf),
    ],
)
def test_the_pass_rule_passes_what_it_passed_and_its_robustness_is_the_bound_minus_the_error(m, passed, robustness):
    judged = outcome(m, 0.05)
    assert judged.passed is passed
    assert judged.robustness[PASS] == pytest.approx(robustness, abs=1e-15)
    assert pass_robustness(m, 0.05) == judged.robustness[PASS]


def test_a_run_passes_when_it_completes_and_satisfies_every_requirement():
    assert outcome(metrics(reach=0.02, settle=0.0), None).passed
    assert not outcome(metrics(reach=0.02, settle=-1e-6), None).passed
    assert not outcome(metrics(error=0.2, reach=0.02), 0.05).passed  # the rule fails
    assert not outcome(metrics(status="failed", reach=0.02), None).passed  # did not complete
    judged = outcome(metrics(reach=0.02, settle=-0.5), 0.05)
    assert judged.lowest() == -0.5 and list(judged.robustness) == [PASS, "reach", "settle"]


def test_names_put_the_rule_first():
    assert requirement_names(["reach", "settle"], True) == [PASS, "reach", "settle"]
    assert requirement_names(["reach"], False) == ["reach"]


def test_a_formula_whose_robustness_is_not_a_number_is_not_satisfied():
    import numpy as np

    from nlmpc_mj.requirements.verdict import evaluate

    t = np.arange(11) * 0.2
    got = evaluate({"root": "always[0,2](sqrt(x) > 0)"}, ("x",), 0.2, {"t": t, "x": -np.ones(11)})
    assert got == {"root": {"robustness": None, "satisfied": False}}
    judged = outcome({"status": "completed", "requirements": got}, None)
    assert not judged.passed and judged.robustness["root"] == -math.inf
