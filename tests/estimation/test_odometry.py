"""Odometry: dead reckoning against the exact unicycle, and its derivatives against finite differences."""

import numpy as np
import pytest

from nlmpc_mj import unicycle
from nlmpc_mj.drive import wheel_increments
from nlmpc_mj.estimation.odometry import integrate, pieces

R, B, H = 0.035, 0.15, 0.002


def test_dead_reckoning_matches_the_exact_unicycle():
    """Two held (u, w), 60 and 40 steps of 2 ms, summed into one arc each: the exact unicycle's end pose."""
    commands = np.array([[0.8, 2.0]] * 60 + [[-0.3, 5.0]] * 40)
    inc = wheel_increments(commands, R, B, H)
    pose = np.array([0.1, -0.2, 0.3])
    end = integrate(pose, pieces(inc, [60]), np.ones(3), R, B).pose
    exact = unicycle.rollout(pose, commands, H)[-1]
    assert end == pytest.approx(exact, abs=1e-12)
    middle = unicycle.exact_step_scalar(pose, commands[0], 60 * H)
    assert unicycle.exact_step_scalar(middle, commands[-1], 40 * H) == pytest.approx(exact, abs=1e-12)


def test_the_derivatives_are_the_finite_differences():
    rng = np.random.default_rng(1)
    inc = rng.normal(3.0, 2.0, (5, 2))  # five arcs, up to about a radian each
    pose, scales = np.array([0.0, 0.0, 0.7]), np.array([1.02, 0.97, 1.1])
    motion = integrate(pose, inc, scales, R, B, derivatives=True)
    eps = 1e-7
    for j in range(3):
        bumped = scales.copy()
        bumped[j] += eps
        fd = (integrate(pose, inc, bumped, R, B).pose - motion.pose) / eps
        assert motion.d_scales[:, j] == pytest.approx(fd, rel=1e-5, abs=1e-8)
    turned = pose + np.array([0.0, 0.0, eps])
    fd = (integrate(turned, inc, scales, R, B).pose - motion.pose) / eps
    assert motion.d_theta0 == pytest.approx(fd, rel=1e-5, abs=1e-8)
    last = inc.copy()  # the last arc's own wheel sensitivity
    for j in range(2):
        last[-1, j] += eps
        fd = (integrate(pose, last, scales, R, B).pose - motion.pose) / eps
        assert motion.d_wheels[-1][:, j] == pytest.approx(fd, rel=1e-5, abs=1e-8)
        last[-1, j] -= eps
