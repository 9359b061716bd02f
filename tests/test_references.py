"""References: the circle (8) and the others satisfy the unicycle kinematics with their u_r, w_r."""

import numpy as np
import pytest

from nlmpc_mj.config.schema import CircleReference, FigureEightReference, SetpointReference, VelocityReference
from nlmpc_mj.references import make_reference


def kinematic_residual(ref, t):
    h = 1e-5
    deriv = (ref.state(t + h) - ref.state(t - h)) / (2 * h)
    u, w = ref.inputs(t).T
    th = ref.state(t)[:, 2]
    return np.abs(deriv - np.stack([u * np.cos(th), u * np.sin(th), w], -1)).max()


def test_paper_circle():
    ref = make_reference(CircleReference(), 30.0)
    t = np.linspace(0, 25, 2001)
    pts = ref.state(t)
    np.testing.assert_allclose(ref.centre, [0.0, 0.4], atol=1e-15)
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1] - 0.4), 0.2, atol=1e-12)
    np.testing.assert_allclose(ref.state(0.0), [0.0, 0.2, 0.0])
    np.testing.assert_allclose(ref.state(10.0)[:2], [0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(ref.inputs(3.0), [2 * np.pi * 0.2 / 10, 2 * np.pi / 10])
    assert ref.state(25.0)[2] == pytest.approx(2 * np.pi * 2.5)  # continuous, 2.5 laps
    assert kinematic_residual(ref, t[1:-1]) < 1e-8


def test_figure_eight_is_kinematically_consistent_and_closes():
    ref = make_reference(FigureEightReference(size=0.5, period=20.0), 40.0)
    t = np.linspace(0.1, 39.9, 997)
    assert kinematic_residual(ref, t) < 2e-3  # tabulated at 1 ms: interpolation error only
    np.testing.assert_allclose(ref.state(0.0), ref.state(20.0), atol=1e-9)


def test_velocity_reference_integrates_its_inputs():
    ref = make_reference(VelocityReference(u_r="0.2", w_r="0.5*sin(0.5*t)", start=(1.0, 2.0, 0.3)), 12.0)
    assert kinematic_residual(ref, np.linspace(0.5, 11.5, 101)) < 1e-3
    # theta(t) = 0.3 + integral of 0.5 sin(0.5 s) ds = 0.3 + 1 - cos(0.5 t)
    assert ref.state(6.0)[2] == pytest.approx(0.3 + 1 - np.cos(3.0), abs=1e-6)


def test_setpoint():
    ref = make_reference(SetpointReference(pose=(1.0, -2.0, 0.5)), 1.0)
    np.testing.assert_array_equal(ref.state(np.array([0.0, 3.0])), [[1.0, -2.0, 0.5]] * 2)
    np.testing.assert_array_equal(ref.inputs(1.0), [0.0, 0.0])
