"""The plan buffer: shifted warm starts and the fallback inputs on failure."""

import numpy as np

from nlmpc_mj.controllers.plan import PlanBuffer


def test_no_solved_plan_yet_means_zero_velocity_and_the_initial_guess():
    buf = PlanBuffer(3, np.array([0.1, 0.2]))
    np.testing.assert_array_equal(buf.shifted(), [[0.1, 0.2]] * 3)
    np.testing.assert_array_equal(buf.fallback(), [0.0, 0.0])


def test_fallback_walks_the_last_plan_then_stops():
    buf = PlanBuffer(3, np.array([0.1, 0.1]))
    plan = np.array([[1.0, 0.1], [2.0, 0.2], [3.0, 0.3]])
    np.testing.assert_array_equal(buf.accept(plan), [1.0, 0.1])
    np.testing.assert_array_equal(buf.shifted(), [[2.0, 0.2], [3.0, 0.3], [3.0, 0.3]])
    np.testing.assert_array_equal(buf.fallback(), [2.0, 0.2])
    np.testing.assert_array_equal(buf.shifted(), [[3.0, 0.3], [3.0, 0.3], [3.0, 0.3]])
    np.testing.assert_array_equal(buf.fallback(), [3.0, 0.3])
    np.testing.assert_array_equal(buf.fallback(), [0.0, 0.0])
    np.testing.assert_array_equal(buf.fallback(), [0.0, 0.0])
    assert buf.failures == 4
