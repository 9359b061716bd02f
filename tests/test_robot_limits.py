"""The robot's derived limits (robot.limits) against what the MJCF robot does, open loop and closed loop.

Open-loop runs drive the MuJoCo plant (plants.make_plant) with held (u, w) commands and read the
achieved velocities, actuator forces and wheel slip from MuJoCo after every physics step (plant.timestep).
"""

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest
from paths import MUJOCO

from nlmpc_mj import load_config, robot, run_experiment
from nlmpc_mj.plants import make_plant

NOMINAL = robot.describe()
"""The default robot's nominal parameters, read from its MJCF."""

DT = 0.2
"""The sample time of the rate bounds tested [s] (fig. 7's)."""
U_TOL = 0.01
"""Forward-speed tolerance [m/s]: 4% of the step, well above the loop's steady error under rolling load."""
W_TOL = 0.1
"""Turn-rate tolerance [rad/s]: the steady error that holds the yaw against the turn's side force is about
0.065 u w rad/s (0.04 at u = 0.3, w = 2.2), and 4% of the step."""
CREEP = 0.02
"""Wheel slip [m/s] below which a wheel grips: above the creep of MuJoCo's soft contacts under a rolling wheel
(docs/robot_limits.md has the measured slips)."""
LIMITS = robot.limits()
DU, DW = LIMITS.du_max(DT)


@dataclass(frozen=True)
class Sample:
    """One held command: per physics step, the achieved [u, w], actuator forces [N m] and wheel slip [m/s]."""

    command: np.ndarray
    achieved: np.ndarray
    force: np.ndarray
    slip: np.ndarray

    def settled(self, tol: np.ndarray) -> bool:
        """Whether the achieved input is within ``tol`` of the command over the last quarter of the sample."""
        tail = self.achieved[-len(self.achieved) // 4 :]
        return bool(np.all(np.abs(tail - self.command) < tol))

    def saturated(self) -> float:
        """Largest fraction of the sample either wheel's actuator force is at its limit (>= 99%)."""
        return float((np.abs(self.force) >= 0.99 * NOMINAL.torque_limit).mean(axis=0).max())

    def late_slip(self, quarter: int = 4) -> float:
        """Largest wheel slip over a quarter of the sample (1 to 4; default the last) [m/s]."""
        n = len(self.slip) // 4
        return float(self.slip[(quarter - 1) * n : quarter * n].max())


def _state(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Achieved [u, w] of the axle midpoint and the two wheels' contact-point slip speeds [m/s]."""
    R = data.xmat[model.body("chassis").id].reshape(3, 3)
    achieved = np.array([data.qvel[:3] @ R[:, 0], (R @ data.qvel[3:6])[2]])
    slip = np.zeros(2)
    for k, side in enumerate(("left", "right")):
        vel = np.zeros(6)  # [angular, linear] at the wheel's centre, world frame
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, model.body(f"{side}_wheel").id, vel, 0)
        contact = vel[3:] + np.cross(vel[:3], [0.0, 0.0, -NOMINAL.wheel_radius])
        slip[k] = np.hypot(contact[0], contact[1])
    return achieved, slip


def drive(commands: list[tuple[float, float]], start: tuple[float, float], ramp: float = 1.0) -> list[Sample]:
    """Ramp from rest to ``start`` over ``ramp`` [s], hold it 0.5 s, then hold each command for DT."""
    cfg = load_config("open_loop.toml", text='initial_state = [0.0, 0.0, 0.0]\n[plant]\ntype = "mujoco"\n')
    plant = make_plant(cfg)
    model, data = plant.model, plant.data
    n_ramp = round(ramp / plant.timestep)
    for i in range(n_ramp):
        plant.apply(np.array(start) * (i + 1) / n_ramp)
        plant.advance(1)
    plant.apply(np.array(start))
    plant.advance(round(0.5 / plant.timestep))
    samples = []
    for command in commands:
        plant.apply(np.array(command))
        rows = []
        for _ in range(round(DT / plant.timestep)):
            plant.advance(1)
            rows.append((*_state(model, data), data.actuator_force.copy()))
        achieved, slip, force = (np.array(column) for column in zip(*rows, strict=True))
        samples.append(Sample(np.array(command), achieved, force, slip))
    assert plant.failure is None
    return samples


def test_a_sequence_of_forward_rate_steps_is_followed_within_each_sample():
    """Steps of du_max from 0.3 m/s, up to 1.06 m/s and back, and below 0.3: each one is followed.

    A zero-order-hold step of a wheel-speed target saturates the proportional loop at full torque for
    about du / a (every step above torque_limit / kv of wheel speed does): the derivation gives that
    ramp the forward share of the sample's ramp time, shares[0] * sample_share = 27% of the sample,
    and the test asserts no more. Going straight, full torque (4.7 m/s^2) is within the grip (4.9 m/s^2),
    so the wheels do not skid.
    """
    levels = [1, 2, 3, 2, 1, 0, -1, 0]
    samples = drive([(0.3 + k * DU, 0.0) for k in levels], start=(0.3, 0.0))
    for sample in samples:
        assert sample.settled(np.array([U_TOL, W_TOL])), sample.command
        assert sample.saturated() <= LIMITS.shares[0] * LIMITS.sample_share(DT)
        assert sample.slip.max() < CREEP


def test_a_step_of_the_papers_size_is_not_followed_within_the_sample():
    """The paper's bounds allow u to step by 1.8 m/s: the wheels saturate the whole sample and fall short."""
    (sample,) = drive([(2.1, 0.0)], start=(0.3, 0.0))
    assert sample.saturated() > 0.99
    assert 2.1 - sample.achieved[-1, 0] > 0.5
    assert not sample.settled(np.array([U_TOL, W_TOL]))


@pytest.mark.parametrize("u", [0.0, 0.3])
def test_turn_rate_steps_are_followed_and_skids_end_within_the_sample(u):
    """Steps of dw_max into a turn, out of it, into the opposite turn and out (at u = 0 and 0.3 m/s).

    Each is followed within the sample, with the wheels saturated no longer than the yaw share of the
    ramp time. The loop's full torque turns the robot at 55 rad/s^2, above the grip-limited 41.7
    rad/s^2 the derivation uses (all of the chassis' side force on one wheel: the split is statically
    indeterminate, and at 2 ms MuJoCo's went to 15/85). A rate bound cannot lower the peak torque of a
    step, so where the split loads one wheel, it skids for part of the ramp: in most steps out of a
    turn and in some into one (which ones depends on the history of the contacts). The test asserts
    that the skid stays below 0.3 m/s and is over before the last quarter of the sample.
    """
    samples = drive([(u, DW), (u, 0.0), (u, -DW), (u, 0.0)], start=(u, 0.0))
    for sample in samples:
        assert sample.settled(np.array([U_TOL, W_TOL])), sample.command
        assert sample.saturated() <= LIMITS.shares[1] * LIMITS.sample_share(DT)
        assert sample.late_slip() < CREEP
        assert sample.slip.max() < 0.3


def test_a_turn_reversal_of_the_papers_size_skids_for_most_of_the_sample():
    """w from 3 to -3 rad/s (a step the paper's bounds allow): saturated for more than 1.5 times the yaw
    share of the ramp time, and still skidding in the third quarter of the sample, by when a step of dw_max
    has stopped skidding (its slip there stays within the creep).

    The third quarter's largest slip falls as the step shrinks (a coarser step overstates the skid), so the bound
    is twice the grip's creep, not a figure of one step.
    """
    _, reversal = drive([(0.3, 3.0), (0.3, -3.0)], start=(0.3, 0.0))
    assert reversal.saturated() > 1.5 * LIMITS.shares[1] * LIMITS.sample_share(DT)
    assert reversal.late_slip(quarter=3) > 2 * CREEP


def _turn(u: float, w: float) -> float:
    """Largest wheel slip [m/s] over 1 s of a steady turn at (u, w), ramped into over 1 s."""
    (sample, *rest) = drive([(u, w)] * 5, start=(u, w))
    return max(s.slip.max() for s in (sample, *rest))


@pytest.mark.parametrize("u", [0.5, 1.0, 2.0])
def test_turning_at_the_lateral_bound_grips(u):
    """|u w| = lateral_accel_max (a third of the steady-turn grip) at slow and fast speeds: no skid."""
    assert _turn(u, LIMITS.lateral_accel_max / u) < CREEP


def test_the_steady_turn_grip_is_where_the_inner_wheel_skids():
    """At 0.8 times the derived lateral grip (3.6 m/s^2) the robot still grips; at 1.2 times it skids."""
    u = 2.0
    assert _turn(u, 0.8 * LIMITS.lateral_accel_grip / u) < 0.05
    assert _turn(u, 1.2 * LIMITS.lateral_accel_grip / u) > 0.5


def test_forward_steps_in_a_turn_at_the_lateral_bound_are_followed_and_regrip_within_the_sample():
    """Speeding up in a turn at u w = lateral_accel_max, by du_max per sample (and du_max with dw_max).

    The saturated ramp forward moves load to the castor, so the inner wheel has less grip than the full
    torque needs while it also holds the turn: it skids for the ramp. The rate bound keeps that ramp
    short enough that the robot follows and grips again within the sample.
    """
    a, u0 = LIMITS.lateral_accel_max, 0.5
    faster = [(u0 + k * DU, a / (u0 + k * DU)) for k in (1, 2, 1, 0)]
    both = [(u0 + DU, a / u0 - DW), (u0, a / u0)]
    for commands in (faster, both):
        for sample in drive(commands, start=(u0, a / u0)):
            assert sample.settled(np.array([U_TOL, W_TOL])), sample.command
            assert sample.late_slip() < CREEP


def test_fig07_feasible_is_smooth_in_the_chassis_mass():
    """Integrated errors at chassis mass x1, x1.001 and x1.01 within 20% of one another.

    With the paper's bounds (fig07_exponential) the wheels saturate and skid, and a run is one realisation of a
    chaotic loop: whether it passes this depends on the step (docs/robot_limits.md).
    """
    errors = []
    for scale in (1.0, 1.001, 1.01):
        cfg = load_config(MUJOCO / "fig07_feasible.toml", [f"plant.mismatch.chassis_mass_scale={scale}"])
        result = run_experiment(cfg)
        assert result.metrics["status"] == "completed"
        errors.append(result.metrics["integrated_error"])
    assert max(errors) <= 1.2 * min(errors), errors


@pytest.mark.parametrize("plant", ["kinematic", "mujoco"])
def test_robot_limits_are_the_configured_robots(plant):
    """du_max and lateral_accel_max = "robot" resolve to plant.robot's limits (the TurtleBot3's here, from its
    MJCF), not the default robot's, on either plant."""
    text = (
        f'[plant]\ntype = "{plant}"\nrobot = "turtlebot3_burger"\n'
        '[controller]\ndu_max = "robot"\nlateral_accel_max = "robot"\n'
    )
    cfg = load_config("tb3.toml", text=text)
    tb3 = robot.limits("turtlebot3_burger")
    assert cfg.controller.du_max == tb3.du_max(cfg.controller.dt)
    assert cfg.controller.lateral_accel_max == tb3.lateral_accel_max
    assert cfg.controller.du_max != LIMITS.du_max(cfg.controller.dt)
