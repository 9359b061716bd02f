"""Building the MuJoCo model of a run: the MJCF robot with the configured mismatch applied.

Geometry, masses and actuator parameters are changed through MjSpec before compiling (MuJoCo then
recomputes everything derived from them); gravity (the floor slope) is a run-time mjModel field.

The scene is parsed once per process and copied for each run. Its skybox is left out of the plant's
model: nothing renders the plant with MuJoCo (recordings use the materials' textures only), and
generating the skybox's 512 x 3072 gradient was nearly all of a compile. Everything else, physics
included, is what compiling the scene file gives.
"""

from __future__ import annotations

import functools
import math
import threading
from pathlib import Path

import mujoco
import numpy as np

from nlmpc_mj import robot
from nlmpc_mj.config.schema import MismatchConfig

WHEELS = ("left", "right")
_COPYING = threading.Lock()


def wheel_radii(mismatch: MismatchConfig) -> tuple[float, float]:
    """True [left, right] wheel radii in [m]."""
    return (
        robot.WHEEL_RADIUS * mismatch.wheel_radius_left_scale,
        robot.WHEEL_RADIUS * mismatch.wheel_radius_right_scale,
    )


def scene_spec(path: Path = robot.SCENE) -> mujoco.MjSpec:
    """A fresh copy of the scene's MjSpec without its skybox (parsed once per process and per version of
    the MJCF files on disk)."""
    files = sorted(path.parent.glob("*.xml"))
    parsed = _parsed(str(path), tuple((str(f), f.stat().st_mtime_ns) for f in files))
    with _COPYING:  # one spec, copied from any thread
        return parsed.copy()


@functools.lru_cache(maxsize=4)
def _parsed(path: str, versions: tuple) -> mujoco.MjSpec:
    """The parsed scene; ``versions`` (the MJCF files' modification times) only keys the cache."""
    spec = mujoco.MjSpec.from_file(path)
    for texture in list(spec.textures):
        if texture.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            spec.delete(texture)
    return spec


def build_spec(mismatch: MismatchConfig, timestep: float) -> mujoco.MjSpec:
    """The scene's MjSpec (:func:`scene_spec`) with every geometric, inertial and actuator mismatch applied."""
    spec = scene_spec()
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
