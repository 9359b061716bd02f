"""simtoreal.openloop: the open-loop drive against the exact unicycle of the true geometry, the planar symmetry
the windows rely on, and the velocity loop's time constant against J_eff / kv."""

from __future__ import annotations

import numpy as np
import pytest

from nlmpc_mj import unicycle
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP
from nlmpc_mj.config.schema import MismatchConfig
from nlmpc_mj.logs.log import RobotLog
from nlmpc_mj.simtoreal.openloop import compile_robot, drive, velocity_time_constant
from nlmpc_mj.studies.fidelity import TARGET_PERCENT


def _constant(u: float, w: float, seconds: float, rate: float = 20.0) -> RobotLog:
    t = np.arange(round(seconds * rate) + 1) / rate
    return RobotLog("constant", t, u_cmd=np.full_like(t, u), w_cmd=np.full_like(t, w))


def test_an_arc_follows_the_unicycle_of_the_true_geometry():
    # The firmware maps (u, w) to wheel speeds with the nominal geometry; the wheels roll on the true ones:
    # u' = u s_r, w' = w s_r / s_b with both radii scaled by s_r and the track by s_b.
    s_r, s_b = 1.03, 1.05
    bot = compile_robot("diffdrive", MismatchConfig(1.03, 1.03, track_width_scale=s_b), DEFAULT_TIMESTEP)
    u, w = 0.2, 0.6
    log = _constant(u, w, 5.0)
    motion = drive(bot, log, np.zeros(3), (u * s_r, w * s_r / s_b))
    expected = np.zeros(3)
    for _ in range(len(log.t) - 1):
        expected = unicycle.exact_step(expected, np.array([u * s_r, w * s_r / s_b]), 0.05)
    assert motion.failure is None
    share = TARGET_PERCENT / 100  # the open-loop fidelity the MuJoCo robot keeps (nlmpc-mj fidelity)
    assert np.hypot(*(motion.pose[-1, :2] - expected[:2])) < share * u * s_r * 5.0
    assert abs(motion.pose[-1, 2] - expected[2]) < share * abs(expected[2])


def test_a_turned_and_moved_start_gives_the_turned_and_moved_motion():
    bot = compile_robot("turtlebot3_burger", MismatchConfig(), DEFAULT_TIMESTEP)
    log = _constant(0.1, 0.5, 3.0)
    base = drive(bot, log, np.zeros(3), (0.1, 0.5)).pose
    x0, y0, th0 = 1.5, -0.7, 2.0
    moved = drive(bot, log, np.array([x0, y0, th0]), (0.1, 0.5)).pose
    c, s = np.cos(th0), np.sin(th0)
    expected_xy = np.column_stack([x0 + c * base[:, 0] - s * base[:, 1], y0 + s * base[:, 0] + c * base[:, 1]])
    np.testing.assert_allclose(moved[:, :2], expected_xy, atol=1e-6)
    np.testing.assert_allclose(moved[:, 2], base[:, 2] + th0, atol=1e-6)


def test_the_slow_loop_time_constant_is_the_effective_inertia_over_kv():
    scale = 0.1
    bot = compile_robot("diffdrive", MismatchConfig(actuator_kv_scale=scale), DEFAULT_TIMESTEP)
    d = bot.nominal
    mass = d.chassis_mass + 2 * d.wheel_mass
    # Each wheel carries half the robot's mass at its rim besides its own spin inertia; the joint damping adds
    # to the actuator's kv.
    inertia = d.wheel_spin_inertia + 0.5 * mass * d.wheel_radius**2
    expected = inertia / (d.kv * scale + d.wheel_damping)
    assert velocity_time_constant(bot) == pytest.approx(expected, rel=0.05)


def test_the_robot_is_compiled_with_the_plants_integrator():
    import mujoco

    from nlmpc_mj.config.schema import MismatchConfig
    from nlmpc_mj.simtoreal.openloop import compile_robot

    default = compile_robot("diffdrive", MismatchConfig(), DEFAULT_TIMESTEP).model
    rk4 = compile_robot("diffdrive", MismatchConfig(), DEFAULT_TIMESTEP, "RK4").model
    assert default.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # the robot file's own
    assert rk4.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
