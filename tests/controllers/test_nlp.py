"""The NLMPC problem (6): its cost by hand, its constraints in every solution, and agreement
between transcriptions and solvers."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from nlmpc_mj import unicycle
from nlmpc_mj.config.schema import ControllerConfig
from nlmpc_mj.controllers.nlp import build_nlp, gauss_newton_hessian, parameter_vector
from nlmpc_mj.controllers.solvers import nlp_solver, succeeded

X0 = np.array([-0.5, 0.5, 1.0])
U_PREV = np.array([0.1, 0.1])


def base(**kw) -> ControllerConfig:
    cfg = ControllerConfig(dt=0.2, prediction_horizon=6, control_horizon=4, **kw)
    return dataclasses.replace(cfg, control_horizon=cfg.control_horizon)


def hand_cost(cfg, U, refs):
    """Criterion (5) computed directly: inputs after m held, gamma^(l-1) Q, Omega, P, R."""
    p, m = cfg.prediction_horizon, cfg.m
    Q, P, R, Om = (np.array(M) for M in (cfg.Q, cfg.P, cfg.R, cfg.terminal_weight))
    x, J = X0.copy(), 0.0
    for l in range(1, p + 1):
        x = unicycle.exact_step(x, U[min(l, m) - 1], cfg.dt)
        e = x - refs[l - 1]
        J += cfg.weight_growth ** (l - 1) * e @ Q @ e
    J += (x - refs[-1]) @ Om @ (x - refs[-1])
    prev = U_PREV
    for l in range(m):
        du = U[l] - prev
        J += U[l] @ P @ U[l] + du @ R @ du
        prev = U[l]
    return J


@pytest.mark.parametrize("transcription", ["single_shooting", "multiple_shooting"])
def test_cost_at_known_inputs_equals_hand_computation(transcription):
    cfg = base(
        transcription=transcription,
        weight_growth=2.0,
        Q=((1.0, 0.2, 0.0), (0.2, 2.0, 0.0), (0.0, 0.0, 0.5)),
        P=((0.3, 0.0), (0.0, 0.1)),
        R=((0.1, 0.0), (0.0, 0.4)),
        terminal_weight=((5.0, 0.0, 0.0), (0.0, 6.0, 0.0), (0.0, 0.0, 7.0)),
    )
    pb = build_nlp(cfg)
    rng = np.random.default_rng(3)
    U = rng.uniform(-1, 1, size=(cfg.m, 2))
    refs = rng.uniform(-0.3, 0.3, size=(cfg.prediction_horizon, 3))
    w = pb.guess(X0, U.T)
    got = float(pb.cost(w, parameter_vector(X0, U_PREV, refs)))
    assert got == pytest.approx(hand_cost(cfg, U, refs), rel=1e-12)


def solve(cfg, refs=None, solver=None):
    pb = build_nlp(cfg)
    name = solver or cfg.solver
    hess = gauss_newton_hessian(pb) if name == "sqp" else None
    S = nlp_solver(pb.nlp, name, 500, hess, cfg.jit, cfg.qp_solver, cfg.stationarity_tol)
    refs = np.zeros((cfg.prediction_horizon, 3)) if refs is None else refs
    par = parameter_vector(X0, U_PREV, refs)
    sol = S(
        x0=pb.guess(X0, np.tile(U_PREV[:, None], (1, cfg.m))), p=par, lbx=pb.lbx, ubx=pb.ubx, lbg=pb.lbg, ubg=pb.ubg
    )
    assert succeeded(S.stats()), S.stats()["return_status"]
    X, U = (np.asarray(v) for v in pb.unpack(sol["x"], par))
    return float(sol["f"]), X.T, U.T


CONSTRAINED = dict(
    weight_growth=2.0,
    u_bounds=(-1.0, 1.5),
    w_bounds=(-2.0, 1.5),
    du_max=(0.5, 1.0),
    position_box=(-0.8, 0.4, -0.1, 0.8),
    terminal_constraint=True,
)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
@pytest.mark.parametrize("transcription", ["single_shooting", "multiple_shooting"])
def test_constraints_hold_in_the_solution(solver, transcription):
    cfg = dataclasses.replace(
        ControllerConfig(dt=0.2, prediction_horizon=10, control_horizon=10, **CONSTRAINED),
        transcription=transcription,
        qp_solver="qrqp",  # daqp gets no step from the infeasible first QP; the controller retries with qrqp
    )
    _, X, U = solve(cfg, solver=solver)
    m = cfg.m
    tol = 1e-6
    assert np.all(U[:, 0] >= -1.0 - tol) and np.all(U[:, 0] <= 1.5 + tol)
    assert np.all(U[:, 1] >= -2.0 - tol) and np.all(U[:, 1] <= 1.5 + tol)
    du = np.abs(np.diff(np.vstack([U_PREV, U[:m]]), axis=0))
    assert np.all(du <= np.array([0.5, 1.0]) + tol)
    assert np.all((X[1:, 0] >= -0.8 - tol) & (X[1:, 0] <= 0.4 + tol))
    assert np.all((X[1:, 1] >= -0.1 - tol) & (X[1:, 1] <= 0.8 + tol))
    np.testing.assert_allclose(X[-1], 0.0, atol=1e-6)
    # The reported prediction is the model's rollout of the reported inputs.
    np.testing.assert_allclose(X, unicycle.rollout(X0, U, cfg.dt), atol=1e-6)
    # Some constraints must be active, or this test checks nothing.
    assert np.isclose(du, [0.5, 1.0], atol=1e-5).any()


@pytest.mark.parametrize("terminal_constraint", [False, True])
def test_transcriptions_and_solvers_reach_the_same_optimum(terminal_constraint):
    results = {}
    for transcription in ("single_shooting", "multiple_shooting"):
        for solver in ("ipopt", "sqp"):
            cfg = ControllerConfig(
                dt=0.2,
                prediction_horizon=10,
                control_horizon=10,
                weight_growth=2.0,
                terminal_constraint=terminal_constraint,
                transcription=transcription,
                solver=solver,
                stationarity_tol=1e-8,  # converged tightly: the optima themselves are compared
            )
            results[(transcription, solver)] = solve(cfg)
            if solver == "sqp":  # at the default tolerance, what the closed loop uses
                results[(transcription, "sqp-default-tol")] = solve(dataclasses.replace(cfg, stationarity_tol=1e-6))
    ref_cost, _, ref_U = results[("single_shooting", "ipopt")]
    for key, (cost, _, U) in results.items():
        loose = key[1] == "sqp-default-tol"
        assert cost == pytest.approx(ref_cost, rel=1e-5 if loose else 1e-6), key
        np.testing.assert_allclose(U, ref_U, atol=1e-3 if loose else 1e-4, err_msg=str(key))


def test_gauss_newton_hessian_equals_2_jt_j_by_finite_differences():
    cfg = ControllerConfig(dt=0.2, prediction_horizon=5, control_horizon=5, weight_growth=2.0)
    pb = build_nlp(cfg)
    w = np.random.default_rng(0).uniform(-1, 1, pb.nlp["x"].numel())
    par = parameter_vector(X0, U_PREV, np.zeros((5, 3)))
    hess = np.asarray(gauss_newton_hessian(pb)(w, par, 0.7, np.zeros(0)))
    r = lambda z: np.asarray(pb.residual(z, par)).ravel()  # noqa: E731
    eps = 1e-6
    J = np.column_stack([(r(w + eps * e) - r(w - eps * e)) / (2 * eps) for e in np.eye(len(w))])
    np.testing.assert_allclose(hess, 0.7 * 2 * J.T @ J, rtol=1e-6, atol=1e-6)
    assert np.linalg.eigvalsh(hess).min() >= -1e-9
    # The cost is exactly the sum of squares the Hessian approximates.
    assert float(pb.cost(w, par)) == pytest.approx(float(r(w) @ r(w)), rel=1e-12)


LATERAL = 0.5
"""|u w| bound [m/s^2] of the lateral tests: fig. 7's unbounded first plan from X0 exceeds twice this."""


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
@pytest.mark.parametrize("transcription", ["single_shooting", "multiple_shooting"])
def test_lateral_acceleration_bound_holds_where_the_unbounded_plan_violates_it(solver, transcription):
    cfg = dataclasses.replace(
        ControllerConfig(dt=0.2, prediction_horizon=10, control_horizon=10, weight_growth=2.0),
        transcription=transcription,
        solver=solver,
    )
    free_cost, _, free_U = solve(cfg)
    cost, X, U = solve(dataclasses.replace(cfg, lateral_accel_max=LATERAL))
    assert np.abs(free_U[:, 0] * free_U[:, 1]).max() > 2 * LATERAL  # the case tests something
    lateral = np.abs(U[:, 0] * U[:, 1])
    assert lateral.max() <= LATERAL + 1e-6
    assert lateral.max() == pytest.approx(LATERAL, abs=1e-5)  # active
    assert cost > free_cost
    np.testing.assert_allclose(X, unicycle.rollout(X0, U, cfg.dt), atol=1e-6)


def test_lateral_bound_rows_are_in_g_per_input():
    """One row u(k+l) w(k+l) per input l = 1..m, bounded by +-a_lat, after the rate rows of that input."""
    cfg = base(du_max=(0.5, 1.0), lateral_accel_max=LATERAL)
    pb = build_nlp(cfg)
    m = cfg.m
    assert pb.nlp["g"].numel() == 3 * m
    np.testing.assert_allclose(pb.lbg.reshape(m, 3), np.tile([-0.5, -1.0, -LATERAL], (m, 1)))
    np.testing.assert_allclose(pb.ubg.reshape(m, 3), np.tile([0.5, 1.0, LATERAL], (m, 1)))
    U = np.random.default_rng(1).uniform(-1, 1, size=(m, 2))
    par = parameter_vector(X0, U_PREV, np.zeros((cfg.prediction_horizon, 3)))
    g = np.asarray(ca.Function("g", [pb.nlp["x"], pb.nlp["p"]], [pb.nlp["g"]])(pb.guess(X0, U.T), par)).ravel()
    np.testing.assert_allclose(g.reshape(m, 3)[:, 2], U[:, 0] * U[:, 1], rtol=1e-12)
