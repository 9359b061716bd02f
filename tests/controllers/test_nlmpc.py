"""The NLMPC controller in closed loop: warm starts, failure handling, and the paper's outcomes."""

import math

import numpy as np
import pytest

from nlmpc_mj import load_config, run_experiment

RUNAWAY = """
duration = 3.0
initial_state = [0.0, 0.0, 0.0]
initial_input = [0.0, 0.0]
[controller]
prediction_horizon = 5
terminal_constraint = true
[reference]
type = "velocity"
u_r = "5*(sign(t-1)+1)/2"
w_r = "0"
"""


def test_failures_apply_the_shifted_last_plan():
    """The reference runs away at 5 m/s after 1 s; the terminal constraint becomes infeasible."""
    r = run_experiment(load_config("runaway.toml", text=RUNAWAY))
    ok = [rec.success for rec in r.control.records]
    first_fail = ok.index(False)
    assert first_fail > 0 and r.metrics["solver_failures"] >= 5
    last_plan = r.control.records[first_fail - 1].predicted_inputs
    applied = np.array(r.control.command)
    j = 1
    while first_fail + j - 1 < len(ok) and not ok[first_fail + j - 1]:
        expected = last_plan[j] if j < 5 else np.zeros(2)
        np.testing.assert_allclose(applied[first_fail + j - 1], expected, atol=1e-12)
        j += 1
    assert j > 1


def test_warm_start_takes_fewer_iterations_than_the_first_solve(paper_run):
    r = paper_run("fig07_exponential")
    iters = [rec.iterations for rec in r.control.records]
    assert np.median(iters[1:]) < iters[0]


@pytest.mark.parametrize("stem", ["fig07_exponential", "fig11_tracking_exponential"])
def test_inputs_stay_within_bounds(paper_run, stem):
    r = paper_run(stem)
    assert r.metrics["input_bound_violations"] == 0
    assert r.metrics["max_abs_input"][0] <= 2.0 + 1e-6


def test_prediction_matches_the_plant_on_the_ideal_plant(paper_run):
    """With no mismatch, the one-step prediction is the next measured state."""
    r = paper_run("fig07_exponential")
    for k in (0, 5, 20):
        np.testing.assert_allclose(r.control.records[k].predicted_states[1], r.control.pose[k + 1], atol=1e-9)


def test_same_config_and_seed_give_the_same_metrics(paper_config, paper_run):
    a = paper_run("fig11_tracking_exponential").metrics  # run earlier in the session, by other controllers
    b = run_experiment(paper_config("fig11_tracking_exponential")).metrics
    for key in ("integrated_error", "final_state", "settling_time", "solver_failures", "max_abs_input"):
        assert a[key] == b[key]


@pytest.mark.parametrize(
    "overrides", [[], ['controller.qp_solver="qrqp"'], ['controller.solver="ipopt"'], ['controller.solver="rti"']]
)
def test_a_non_finite_measurement_fails_the_solve_silently_with_a_status_that_names_it(capfd, overrides):
    """CasADi's per-evaluation NaN/Inf warnings are off (show_eval_warnings): the failed solve is counted by its
    status, and nothing is printed."""
    from nlmpc_mj.controllers import make_controller
    from nlmpc_mj.references import make_reference

    cfg = load_config("paper/fig07_exponential", overrides)
    controller = make_controller(cfg, make_reference(cfg.reference, 20.0))
    capfd.readouterr()
    for state in ([np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0], [1e300, 0.0, 0.0]):
        u, record = controller.compute(0.0, np.array(state))
        assert not record.success and np.all(np.isfinite(u))
        if not np.isfinite(state[0]) and cfg.controller.solver != "ipopt":
            assert "non-finite parameters" in record.status
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")


def test_accept_suboptimal_off_or_on_gives_fig07_bit_for_bit(paper_run, paper_config):
    """No solve of fig. 7 stops at max_iter, so the option changes nothing there; and the default still gives
    the committed reproduction's final error (experiments/paper/reproduction.md: 3.9e-04 m)."""
    from nlmpc_mj import with_values

    off = paper_run("fig07_exponential")
    on = run_experiment(with_values(paper_config("fig07_exponential"), {"controller.accept_suboptimal": True}))
    np.testing.assert_array_equal(np.array(on.control.pose), np.array(off.control.pose))
    np.testing.assert_array_equal(np.array(on.control.command), np.array(off.control.command))
    assert off.metrics["final_position_error"] == pytest.approx(3.9e-4, abs=0.05e-4)


@pytest.mark.parametrize("accept", [False, True])
def test_accept_suboptimal_takes_a_feasible_solve_stopped_at_max_iter(accept):
    """Three iterations from fig. 7's pose: the solve stops at the limit at a point within the input bounds."""
    from nlmpc_mj.controllers import make_controller
    from nlmpc_mj.references import make_reference

    cfg = load_config(
        "paper/fig07_exponential", ["controller.max_iter=3", f"controller.accept_suboptimal={str(accept).lower()}"]
    )
    controller = make_controller(cfg, make_reference(cfg.reference, 20.0))
    u, record = controller.compute(0.0, np.array(cfg.initial_state))
    assert record.status.endswith("Maximum_Iterations_Exceeded")
    plan = record.predicted_inputs[0]
    assert np.all(np.abs(plan) <= np.array([2.0, 3.0]) + 1e-9) and np.any(plan != 0.0)
    assert record.success is accept
    np.testing.assert_array_equal(u, plan if accept else np.zeros(2))  # off: no plan yet, so zero velocity


def test_accept_suboptimal_does_not_take_an_infeasible_terminal_constraint():
    """From (3, 3) the goal is 4.24 m away, beyond the 2 m/s x 2 s = 4 m the horizon can drive: fig. 8's
    terminal constraint cannot hold, and the option leaves such a solve failed."""
    cfg = load_config(
        "paper/fig08_terminal_constraint",
        ["duration=1.0", "initial_state=[3.0, 3.0, 0.5]", "controller.accept_suboptimal=true"],
    )
    r = run_experiment(cfg)
    assert r.metrics["solver_failures"] == r.metrics["steps"]
    assert r.metrics["final_position_error"] == pytest.approx(math.hypot(3.0, 3.0), abs=1e-9)
