"""The CasADi discretisations: one-step prediction error against the exact solution, and every CasADi model
Function against NumPy's evaluation of the same definition (nlmpc_mj.unicycle)."""

import casadi as ca
import numpy as np
import pytest

from nlmpc_mj import unicycle
from nlmpc_mj.controllers.dynamics import CASADI, model_function, step_function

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


def draws(n=300, seed=4):
    """Random poses and inputs, with turn rates at and around zero and on both sides of the series' switch
    (|w| h / 2 = SERIES_BELOW at h = 0.2)."""
    rng = np.random.default_rng(seed)
    states = rng.uniform(-4.0, 4.0, (n, 3))
    inputs = np.column_stack([rng.uniform(-2.0, 2.0, n), rng.uniform(-3.0, 3.0, n)])
    switch = unicycle.SERIES_BELOW / 0.1
    special = [0.0, 1e-15, -1e-12, 1e-9, -1e-6, switch * (1 - 1e-9), -switch * (1 + 1e-9), switch, 10 * switch]
    inputs[: len(special), 1] = special
    return states, inputs


def evaluate(F, *columns):
    return np.array([np.asarray(F(*args)).ravel() for args in zip(*columns, strict=True)])


def numpy_parts(a):
    return tuple(a[:, i] for i in range(a.shape[1]))


@pytest.mark.parametrize("kind", ["exact", "rk4"])
def test_the_casadi_steps_are_the_numpy_unicycle(kind):
    """Both evaluate nlmpc_mj.unicycle's one definition: equal to round-off (the exact step's sinc is a series
    below the switch in CasADi, np.sinc in NumPy), at every turn rate down to zero."""
    states, inputs = draws()
    got = evaluate(step_function(kind, 0.2), states, inputs)
    if kind == "exact":
        expected = unicycle.exact_step(states, inputs, 0.2)
    else:
        expected = np.column_stack(unicycle.rk4_step(unicycle.NUMPY, numpy_parts(states), numpy_parts(inputs), 0.2, 4))
    assert np.max(np.abs(got - expected)) <= 1e-14


@pytest.mark.parametrize("kind", ["exact", "rk4"])
@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_the_adaptive_model_functions_are_the_numpy_models_through_the_input_map(kind, model):
    """model_function(..., adaptive=True) with a random M against NumPy's evaluation of the same model: the
    pose moved by M times the (held or ramping) velocities."""
    states, inputs = draws(seed=5)
    rng = np.random.default_rng(6)
    maps = rng.normal(1.0, 0.1, (len(states), 4))
    velocities = inputs[:, ::-1] * 0.3  # the dynamic model's velocity states
    F = model_function(model, kind, 0.2, 4, adaptive=True)
    if model == "kinematic":
        got = evaluate(F, states, inputs, maps)
    else:
        got = evaluate(F, np.column_stack([states, velocities]), inputs, maps)
    expected = []
    for pose, u, m, v in zip(states, inputs, maps, velocities, strict=True):
        M = m.reshape(2, 2)
        if model == "kinematic":
            if kind == "exact":
                expected.append(unicycle.exact_step(pose, M @ u, 0.2))
            else:
                expected.append(unicycle.rk4_step(unicycle.NUMPY, pose, M @ u, 0.2, 4))
        else:
            if kind == "exact":
                end = unicycle.ramp_exact(unicycle.NUMPY, pose, M @ v, M @ u, 0.2)
            else:
                end = unicycle.ramp_rk4(unicycle.NUMPY, pose, M @ v, M @ u, 0.2, 4)
            expected.append(np.concatenate([end, v + 0.2 * u]))
    assert np.max(np.abs(got - np.array(expected, dtype=float))) <= 1e-14


def test_the_casadi_sinc_is_numpys_on_both_sides_of_its_series():
    a = np.array([0.0, 1e-12, -3e-9, 0.99e-4, -1.01e-4, 0.3, -2.0, 3.1])
    got = np.array([float(CASADI.sinc(ca.DM(v))) for v in a])
    assert np.max(np.abs(got - unicycle.sinc(a))) <= 2e-16
