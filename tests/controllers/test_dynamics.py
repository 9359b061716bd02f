"""The CasADi discretisations: one-step prediction error against the exact solution."""

import casadi as ca
import numpy as np
import pytest

from nlmpc_mj import unicycle
from nlmpc_mj.controllers.dynamics import step_function

CASES = [(2.0, 3.0), (-2.0, -3.0), (0.5, 0.0), (1.0, 1e-7), (0.0, 2.0)]


@pytest.mark.parametrize("command", CASES)
def test_exact_discretisation_is_exact(command):
    F = step_function("exact", 0.2)
    state = np.array([-0.5, 0.5, 1.0])
    got = np.asarray(F(state, command)).ravel()
    assert np.max(np.abs(got - unicycle.exact_step(state, np.array(command), 0.2))) <= 1e-12


@pytest.mark.parametrize("command", CASES)
def test_rk4_default_substeps_within_1e_6(command):
    """RK4 with the default 4 substeps at the paper's dt = 0.2 and the bounds' largest inputs."""
    F = step_function("rk4", 0.2, substeps=4)
    state = np.array([-0.5, 0.5, 1.0])
    got = np.asarray(F(state, command)).ravel()
    assert np.max(np.abs(got - unicycle.exact_step(state, np.array(command), 0.2))) <= 1e-6


def test_exact_step_derivatives_are_finite_at_zero_turn_rate():
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    F = step_function("exact", 0.2)
    J = ca.Function("J", [x, u], [ca.jacobian(F(x, u), u)])
    jac = np.asarray(J([0.0, 0.0, 0.3], [1.0, 0.0]))
    assert np.all(np.isfinite(jac))
    # d x+/d u at w = 0 is h [cos th, sin th, 0]
    np.testing.assert_allclose(jac[:, 0], 0.2 * np.array([np.cos(0.3), np.sin(0.3), 0.0]), atol=1e-12)
