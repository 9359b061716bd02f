"""The unicycle's one definition: the exact step against independent solutions, its float and NumPy evaluations
against each other, RK4 and the dynamic extension against the exact step."""

import numpy as np
import pytest

from nlmpc_mj import unicycle


def closed_form(state, command, h):
    """The textbook form x+ = x + (u/w)(sin(th + wh) - sin th), valid for w != 0."""
    x, y, th = state
    u, w = command
    return np.array(
        [x + u / w * (np.sin(th + w * h) - np.sin(th)), y - u / w * (np.cos(th + w * h) - np.cos(th)), th + w * h]
    )


def rk4(state, command, h, n=20000):
    s = np.array(state, dtype=float)
    dt = h / n
    f = lambda z: unicycle.velocity(z, np.asarray(command))  # noqa: E731
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + dt / 2 * k1)
        k3 = f(s + dt / 2 * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


@pytest.mark.parametrize("command", [(2.0, 3.0), (-1.5, 0.7), (0.3, -3.0), (1.0, 1e-9)])
def test_exact_step_matches_closed_form_and_fine_integration(command):
    state = np.array([0.3, -0.2, 1.1])
    got = unicycle.exact_step(state, np.array(command), 0.2)
    np.testing.assert_allclose(got, rk4(state, command, 0.2), atol=1e-10)
    if abs(command[1]) > 1e-6:
        np.testing.assert_allclose(got, closed_form(state, command, 0.2), atol=1e-12)


def test_straight_line_when_w_is_zero():
    got = unicycle.exact_step(np.array([1.0, 2.0, np.pi / 3]), np.array([2.0, 0.0]), 0.5)
    np.testing.assert_allclose(got, [1.0 + np.cos(np.pi / 3), 2.0 + np.sin(np.pi / 3), np.pi / 3], atol=1e-15)


def test_steps_compose():
    """Flow property: one step of h1 + h2 equals a step of h1 then one of h2."""
    s, c = np.array([0.1, 0.2, -0.4]), np.array([1.3, -2.1])
    one = unicycle.exact_step(s, c, 0.7)
    two = unicycle.exact_step(unicycle.exact_step(s, c, 0.3), c, 0.4)
    np.testing.assert_allclose(one, two, atol=1e-14)


def test_theta_is_not_wrapped():
    end = unicycle.rollout(np.zeros(3), np.tile([0.1, 3.0], (10, 1)), 1.0)[-1]
    assert end[2] == pytest.approx(30.0)


def test_the_float_evaluation_is_the_numpy_one_down_to_zero_turn_rate():
    """exact_step_scalar (math's sin and cos, a series below the switch) against exact_step (np.sinc)."""
    rng = np.random.default_rng(8)
    states = rng.uniform(-4.0, 4.0, (200, 3))
    commands = np.column_stack([rng.uniform(-2, 2, 200), rng.uniform(-3, 3, 200)])
    commands[:6, 1] = [0.0, 1e-14, -1e-9, unicycle.SERIES_BELOW / 0.1, -0.99e-3, 1.01e-3]
    got = np.array([unicycle.exact_step_scalar(s, c, 0.2) for s, c in zip(states, commands, strict=True)])
    assert np.max(np.abs(got - unicycle.exact_step(states, commands, 0.2))) <= 1e-14


def test_rk4_of_the_definition_converges_to_its_exact_step():
    """The NumPy RK4 step at 4 substeps is within 1e-6 of the exact step, and 16 substeps is 4^4 closer."""
    state, command = (0.3, -0.2, 1.1), (2.0, 3.0)
    exact = unicycle.exact_step(np.array(state), np.array(command), 0.2)
    coarse = np.abs(np.array(unicycle.rk4_step(unicycle.NUMPY, state, command, 0.2, 4)) - exact).max()
    fine = np.abs(np.array(unicycle.rk4_step(unicycle.NUMPY, state, command, 0.2, 16)) - exact).max()
    assert coarse <= 1e-6
    assert fine == pytest.approx(coarse / 4**4, rel=0.1)


def test_a_ramp_with_no_acceleration_is_the_held_step():
    """The dynamic extension's step with a = alpha = 0: the held step (quadrature of a held input)."""
    state, velocity = (0.3, -0.2, 1.1), (1.5, -2.0)
    held = unicycle.exact_step(np.array(state), np.array(velocity), 0.2)
    assert unicycle.ramp_exact(unicycle.NUMPY, state, velocity, (0.0, 0.0), 0.2) == pytest.approx(held, abs=1e-13)
    assert unicycle.ramp_rk4(unicycle.NUMPY, state, velocity, (0.0, 0.0), 0.2, 4) == pytest.approx(
        unicycle.rk4_step(unicycle.NUMPY, state, velocity, 0.2, 4), abs=1e-15
    )
