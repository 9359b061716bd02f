"""Building the MuJoCo model of a run: the MJCF robot with the configured mismatch applied.

Geometry, masses and actuator parameters are changed through MjSpec before compiling (MuJoCo then
recomputes everything derived from them); gravity (the floor slope) is a run-time mjModel field.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from nlmpc_mj import robot
from nlmpc_mj.config import MismatchConfig

WHEELS = ("left", "right")


def wheel_radii(mismatch: MismatchConfig) -> tuple[float, float]:
    """True [left, right] wheel radii in [m]."""
    return (
        robot.WHEEL_RADIUS * mismatch.wheel_radius_left_scale,
        robot.WHEEL_RADIUS * mismatch.wheel_radius_right_scale,
    )


def build_spec(mismatch: MismatchConfig, timestep: float) -> mujoco.MjSpec:
    """The scene's MjSpec with every geometric, inertial and actuator mismatch applied."""
    spec = mujoco.MjSpec.from_file(str(robot.SCENE))
    spec.option.timestep = timestep
    for side, radius in zip(WHEELS, wheel_radii(mismatch), strict=True):
        scale = radius / robot.WHEEL_RADIUS
        spec.geom(f"{side}_wheel_collision").size[0] = radius
        spec.geom(f"{side}_wheel_visual").size[0] = radius
        body = spec.body(f"{side}_wheel")
        body.inertia = np.asarray(body.inertia) * scale**2  # same mass, radius scaled
        body.pos[1] = np.sign(body.pos[1]) * 0.5 * robot.TRACK_WIDTH * mismatch.track_width_scale
        if mismatch.wheel_friction is not None:
            spec.geom(f"{side}_wheel_collision").friction = list(mismatch.wheel_friction)
    chassis = spec.body("chassis")
    chassis.mass = chassis.mass * mismatch.chassis_mass_scale
    chassis.inertia = np.asarray(chassis.inertia) * mismatch.chassis_mass_scale
    chassis.ipos[0] += mismatch.com_offset[0]
    chassis.ipos[1] += mismatch.com_offset[1]
    if mismatch.castor_friction is not None:
        castor = spec.geom("castor_collision")
        castor.condim = 6 if any(mismatch.castor_friction[1:]) else 3
        castor.friction = list(mismatch.castor_friction)
    for side in WHEELS:
        act = spec.actuator(f"{side}_wheel")
        act.gainprm[0] = robot.WHEEL_KV * mismatch.actuator_kv_scale
        act.biasprm[2] = -robot.WHEEL_KV * mismatch.actuator_kv_scale
        limit = mismatch.wheel_torque_limit if mismatch.wheel_torque_limit is not None else robot.WHEEL_TORQUE_LIMIT
        act.forcerange = [-limit, limit]
        if mismatch.actuation_delay > 0:
            act.delay = mismatch.actuation_delay
            act.nsample = math.ceil(mismatch.actuation_delay / timestep) + 2
    return spec


def build_model(mismatch: MismatchConfig, timestep: float) -> mujoco.MjModel:
    """Compile the robot with its mismatch; tilt gravity for a floor slope (downhill towards +x)."""
    model = build_spec(mismatch, timestep).compile()
    slope = math.radians(mismatch.floor_slope)
    g = float(np.linalg.norm(model.opt.gravity))
    model.opt.gravity[:] = [g * math.sin(slope), 0.0, -g * math.cos(slope)]
    # A blow-up must end the run, never be silently reset.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    return model
