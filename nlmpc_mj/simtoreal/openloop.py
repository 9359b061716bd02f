"""Driving the MuJoCo robot open loop with a log's commands, held per sample, on the log's time base.

The commands reach the wheels as the plant's do: (u, w) become wheel-speed targets through the robot's
NOMINAL wheel radius and track width (the robot's firmware believes them, whatever the true wheels are);
logged wheel-speed commands are the targets directly. One compiled model per parameter set, and one call to
MuJoCo's rollout for the whole log (the steps run in C): a 60 s log at the 1 ms default step is about 0.5 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from nlmpc_mj import robot
from nlmpc_mj.config.schema import Integrator, MismatchConfig
from nlmpc_mj.logs.log import LogError, RobotLog
from nlmpc_mj.plants.model import DEFAULT_INTEGRATOR, build_model, wheel_radii
from nlmpc_mj.plants.mujoco_log import Capture, install
from nlmpc_mj.plants.mujoco_plant import euler, unwrap_from
from nlmpc_mj.robot import RobotDescription

_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel, ... in that order


@dataclass(frozen=True)
class Motion:
    """The simulated robot on a log's time base.

    Attributes:
        pose: Chassis pose [x, y, theta] per log sample [m, m, rad], theta unwrapped, shape (n, 3).
        wheel_angles: Wheel hinge angles [left, right] per log sample [rad], shape (n, 2).
        failure: Why the simulation stopped early (a non-finite state), or None; the rows after it are NaN.
    """

    pose: np.ndarray
    wheel_angles: np.ndarray
    failure: str | None = None


@dataclass(frozen=True)
class Robot:
    """A compiled robot for open-loop drives: the model with one parameter set, and the nominal geometry its
    wheel-speed targets come from.

    Attributes:
        model: The compiled scene (robot and floor) with the mismatch applied.
        nominal: The robot's nominal parameters (the firmware's geometry).
        radii: True [left, right] wheel radii [m].
        track: True track width [m].
    """

    model: mujoco.MjModel
    nominal: RobotDescription
    radii: tuple[float, float]
    track: float


def compile_robot(
    robot_name: str, mismatch: MismatchConfig, timestep: float, integrator: Integrator = DEFAULT_INTEGRATOR
) -> Robot:
    """The robot (``plant.robot``: a shipped name or an MJCF path) compiled with ``mismatch`` at ``timestep``
    [s] with ``integrator`` (``plant.integrator``), as the MuJoCo plant builds it."""
    install()  # MuJoCo's warnings counted, not printed per occurrence (plants/mujoco_log.py)
    with Capture():
        model = build_model(mismatch, timestep, robot_name, integrator)
    nominal = robot.describe(robot_name)
    track = nominal.track_width * mismatch.track_width_scale
    return Robot(model, nominal, wheel_radii(mismatch, nominal), track)


def wheel_targets(log: RobotLog, nominal: RobotDescription) -> np.ndarray:
    """The wheel-speed targets [left, right] [rad/s] of each sample, shape (n, 2): the logged wheel commands,
    or the logged (u, w) through the nominal geometry."""
    if log.left_cmd is not None and log.right_cmd is not None:
        return np.column_stack([log.left_cmd, log.right_cmd])
    if log.u_cmd is None or log.w_cmd is None:
        raise LogError(f"{log.source}: the log has no commands (u_cmd, w_cmd or left_cmd, right_cmd)")
    return np.column_stack(robot.wheel_speeds(log.u_cmd, log.w_cmd, nominal))


def sample_steps(t: np.ndarray, timestep: float) -> np.ndarray:
    """The physics step count from ``t[0]`` to each sample, shape (n,): the log's times rounded to the step."""
    return np.rint((t - t[0]) / timestep).astype(int)


def drive(bot: Robot, log: RobotLog, start: np.ndarray, velocity: tuple[float, float] = (0.0, 0.0)) -> Motion:
    """Drive ``bot`` with ``log``'s commands, each held from its sample to the next, from ``start``.

    Args:
        bot: The compiled robot.
        log: The log: its time base and commands.
        start: The pose [x, y, theta] at ``log.t[0]`` [m, m, rad].
        velocity: The chassis' forward speed and turn rate (u, w) at the start [m/s, rad/s]; the wheels spin
            at the speeds those take on the true wheels, rolling without slip.

    Returns:
        The pose and wheel angles at every sample of the log.
    """
    m = bot.model
    h = float(m.opt.timestep)
    steps = sample_steps(log.t, h)
    targets = wheel_targets(log, bot.nominal)
    per_step = np.repeat(targets[:-1], np.diff(steps), axis=0)
    data = mujoco.MjData(m)
    initial = _initial_state(bot, data, np.asarray(start, dtype=float), velocity)
    n = len(log.t)
    pose = np.full((n, 3), np.nan)
    wheels = np.full((n, 2), np.nan)
    pose[0] = start
    wheels[0] = 0.0
    if len(per_step) == 0:
        return Motion(pose, wheels)
    with Capture():
        states, _ = rollout.rollout(m, data, initial_state=initial[None], control=per_step[None])
    qpos = states[0, :, 1 : 1 + m.nq]
    sampled = qpos[steps[1:] - 1]  # the state after the last step before each later sample
    finite = np.all(np.isfinite(sampled), axis=1)
    good = int(np.argmin(finite)) if not finite.all() else len(sampled)
    yaw = unwrap_from(float(start[2]), euler(sampled[:good, 3:7])[:, 0])
    pose[1 : 1 + good, :2] = sampled[:good, :2]
    pose[1 : 1 + good, 2] = yaw
    wheels[1 : 1 + good] = sampled[:good, [7, 8]] - initial[1 + 7 : 1 + 9]
    return Motion(pose, wheels, None if good == len(sampled) else "non-finite state")


def _initial_state(bot: Robot, data: mujoco.MjData, start: np.ndarray, velocity: tuple[float, float]) -> np.ndarray:
    """MuJoCo's full physics state of the robot at ``start``, placed as the plant places it (the home keyframe,
    then the chassis at the mean wheel radius), moving at ``velocity``."""
    m = bot.model
    home = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    if home >= 0:
        mujoco.mj_resetDataKeyframe(m, data, home)
    x, y, th = start
    u, w = velocity
    data.qpos[:3] = [x, y, float(np.mean(bot.radii))]
    data.qpos[3:7] = [np.cos(th / 2), 0.0, 0.0, np.sin(th / 2)]
    data.qvel[:3] = [u * np.cos(th), u * np.sin(th), 0.0]
    data.qvel[3:6] = [0.0, 0.0, w]  # body frame; the chassis is upright
    left, right = bot.radii
    data.qvel[6:8] = [(u - 0.5 * bot.track * w) / left, (u + 0.5 * bot.track * w) / right]
    mujoco.mj_forward(m, data)
    state = np.empty(mujoco.mj_stateSize(m, _SPEC))
    mujoco.mj_getState(m, data, state, _SPEC)
    return state


SETTLE = 0.5
"""Rest [s] before the time constant's step: a robot whose wheels' radii differ from nominal starts with its castor
off (or into) the floor and settles first."""


def velocity_time_constant(bot: Robot, speed: float = 0.02, duration: float = 2.0) -> float:
    """The velocity loop's time constant [s]: the time the chassis takes, after a small step of forward speed
    ``speed`` [m/s] from rest (after :data:`SETTLE`), to reach 1 - 1/e of its final speed (the chassis, not the
    wheels: a wheel spins up within a few steps, slipping, and the robot's mass follows; small, so that the
    torque limit does not cut the step into a ramp); inf if it never does within ``duration`` [s]."""
    h = float(bot.model.opt.timestep)
    t = np.arange(0.0, SETTLE + duration + h / 2, h)
    rest = round(SETTLE / h)
    u = np.where(np.arange(len(t)) >= rest, speed, 0.0)
    log = RobotLog("step", t, u_cmd=u, w_cmd=np.zeros_like(t))
    motion = drive(bot, log, np.zeros(3))
    step = np.diff(motion.pose[rest:, :2], axis=0)
    heading = motion.pose[rest + 1 :, 2]
    forward = (step[:, 0] * np.cos(heading) + step[:, 1] * np.sin(heading)) / h  # each step's, ending at it
    final = forward[-len(forward) // 10 :].mean()
    reached = np.flatnonzero(forward >= (1 - np.exp(-1)) * final)
    return float(h * (reached[0] + 1)) if len(reached) and final > 0 else float("inf")
