"""The successively linearised MPC: its linearisation, and the failures the paper reports."""

import numpy as np
import pytest

from nlmpc_mj import run_experiment, unicycle
from nlmpc_mj.controllers.linearised import controllable, linearisation


def test_linearisation_matches_finite_differences_of_the_exact_step():
    x, u, dt, eps = np.array([0.2, -0.1, 0.7]), np.array([1.3, 0.0]), 0.1, 1e-6
    Ad, Bd = linearisation(x, u, dt)
    # The model is linearised at w = 0 here; the exact step's Jacobian then equals the expm form.
    num_A = np.column_stack(
        [
            (unicycle.exact_step(x + eps * e, u, dt) - unicycle.exact_step(x - eps * e, u, dt)) / (2 * eps)
            for e in np.eye(3)
        ]
    )
    num_B = np.column_stack(
        [
            (unicycle.exact_step(x, u + eps * e, dt) - unicycle.exact_step(x, u - eps * e, dt)) / (2 * eps)
            for e in np.eye(2)
        ]
    )
    np.testing.assert_allclose(Ad, num_A, atol=1e-8)
    np.testing.assert_allclose(Bd, num_B, atol=1e-8)


def test_linearisation_at_rest_is_uncontrollable_and_moving_is_controllable():
    assert not controllable(*linearisation(np.array([0.0, 0.0, 0.3]), np.zeros(2), 0.2))
    assert controllable(*linearisation(np.array([0.0, 0.0, 0.3]), np.array([0.2, 0.0]), 0.2))


def test_tracking_runs_and_converges(paper_run):
    r = paper_run("fig10_tracking_linearised")
    assert r.metrics["solver_failures"] == 0
    assert r.metrics["final_position_error"] < 0.01


def test_terminal_constraint_is_reported_as_solver_failures(paper_run):
    r = paper_run("linearised_tracking_terminal_constraint")
    statuses = r.control.status()
    assert r.metrics["solver_failures"] == r.metrics["steps"]
    assert "failed:uncontrollable_linearisation" in statuses
    assert any(s.startswith("failed:") and "uncontrollable" not in s for s in statuses)  # infeasible QPs


def test_stabilisation_from_rest_fails_on_the_uncontrollable_linearisation(paper_config):
    r = run_experiment(paper_config("fig07_exponential", 'controller.type="linearised"', "initial_input=[0.0, 0.0]"))
    assert r.control.status()[0] == "failed:uncontrollable_linearisation"
    # With the plan used up it commands zero, stays at rest and never recovers.
    assert r.metrics["final_state"] == pytest.approx([-0.5, 0.5, 1.0])


def test_daqp_and_qrqp_give_the_same_closed_loop_on_circle_tracking(paper_config):
    """On fig. 10 the linearisation is controllable and the QPs are non-degenerate: one optimum, so the
    two solvers' closed loops agree to rounding (bound 1e-8 m)."""
    runs = {
        qp: run_experiment(paper_config("fig10_tracking_linearised", f'controller.qp_solver="{qp}"'))
        for qp in ("daqp", "qrqp")
    }
    for r in runs.values():
        assert r.metrics["solver_failures"] == 0
    np.testing.assert_allclose(runs["daqp"].poses, runs["qrqp"].poses, rtol=0, atol=1e-8)
    assert runs["daqp"].config.controller.qp_solver == "daqp"


def test_the_default_qp_solver_of_the_linearised_mpc_is_qrqp(paper_run, paper_config):
    default = paper_run("fig10_tracking_linearised")
    qrqp = run_experiment(paper_config("fig10_tracking_linearised", 'controller.qp_solver="qrqp"'))
    assert default.config.controller.qp_solver == "qrqp"
    np.testing.assert_array_equal(default.poses, qrqp.poses)


@pytest.mark.parametrize("qp_solver", ["daqp", "qrqp"])
def test_lateral_bound_is_imposed_linearised_at_the_previous_input(paper_run, paper_config, qp_solver):
    """|u w| <= a_lat to first order at u(k): u w - du dw = u0 w0 + w0 du + u0 dw is within +-a_lat, where
    fig. 10's unbounded first turn exceeds twice a_lat."""
    a_lat = 0.3
    free = paper_run("fig10_tracking_linearised")
    bounded = run_experiment(
        paper_config(
            "fig10_tracking_linearised", f"controller.lateral_accel_max={a_lat}", f'controller.qp_solver="{qp_solver}"'
        )
    )
    assert np.abs(np.prod(np.array(free.control.command), axis=1)).max() > 2 * a_lat
    assert bounded.metrics["solver_failures"] == 0
    previous = np.array(bounded.config.initial_input)
    for record in bounded.control.records:
        for u in record.predicted_inputs[: bounded.config.controller.m]:
            d = u - previous
            first_order = previous[0] * previous[1] + previous[1] * d[0] + previous[0] * d[1]
            assert abs(first_order) <= a_lat + 1e-6
        previous = record.predicted_inputs[0]
    C = np.array(bounded.control.command)
    assert np.abs(C[:, 0] * C[:, 1]).max() < np.abs(np.prod(np.array(free.control.command), axis=1)).max() / 4


def test_a_failed_daqp_solve_names_daqps_exit_flag():
    """CasADi reports daqp's exit flag as a bare number ("-1"): the solve record names it."""
    from nlmpc_mj import load_config, run_experiment

    cfg = load_config(
        "paper/fig09_exponential_terminal_constraint",
        [
            "controller.prediction_horizon=3",
            "controller.control_horizon=3",
            "duration=2.0",
            'controller.type="linearised"',
            'controller.qp_solver="daqp"',
        ],
    )
    solver = run_experiment(cfg).metrics["warnings"]["solver"]
    assert "daqp: infeasible (-1)" in solver and "-1" not in solver
