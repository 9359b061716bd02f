"""The robot's nominal physical parameters, read from its compiled MJCF: the one source of truth.

A robot is an MJCF file that follows the naming convention of mjcf/README.md (which bodies, joints, geoms
and actuators are the chassis, the two wheels and the castor): a shipped one by name (mjcf/<name>.xml, e.g.
"diffdrive") or any file by path. :func:`describe` compiles it and reads its :class:`RobotDescription`; the
plant's unicycle-to-wheel mapping (:func:`wheel_speeds`) and mismatch scaling use it, and :func:`limits`
derives from it what the robot can do per sample (input rates, lateral acceleration; docs/robot_limits.md).
The model cards (docs/robots/) state the values, and tests check them against the compiled models.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import mujoco
import numpy as np

from nlmpc_mj.errors import NlmpcMjError


def _mjcf_dir() -> Path:
    packaged = Path(__file__).resolve().parent / "mjcf"
    return packaged if packaged.is_dir() else Path(__file__).resolve().parent.parent / "mjcf"


MJCF_DIR = _mjcf_dir()
"""mjcf/: inside the installed package, or beside it in a source checkout."""
FLOOR = MJCF_DIR / "floor.xml"
"""The world every robot drives in: floor, light and visual settings, no robot."""
SCENE = MJCF_DIR / "scene.xml"
"""The default robot on the floor, for MuJoCo's viewer (``python -m mujoco.viewer --mjcf mjcf/scene.xml``)."""
NOT_ROBOTS = ("floor", "scene")
"""Files of mjcf/ that are not robots."""
DEFAULT_ROBOT = "diffdrive"
"""The robot of ``plant.robot`` when a config names none."""

CHASSIS = "chassis"
"""The chassis body: a child of the world body on a free joint, its frame at the axle midpoint (x forward, z up)."""
WHEELS = ("left", "right")
"""The wheels' prefixes: bodies, hinge joints and velocity actuators ``<side>_wheel``, contact geoms
``<side>_wheel_collision``; the left wheel at +y."""
CASTOR_GEOM = "castor_collision"
"""The castor's contact geom, on the chassis."""


class RobotError(NlmpcMjError, ValueError):
    """A robot cannot be described: unknown name, missing file, an MJCF that does not compile, or one that
    breaks the naming convention. The message is one line and says what is wrong."""


Speed = TypeVar("Speed", float, np.ndarray)
"""A speed, or an array of speeds (elementwise)."""


def wheel_speeds(u: Speed, w: Speed, robot: RobotDescription | None = None) -> tuple[Speed, Speed]:
    """Left and right wheel speeds in [rad/s] for forward speed u [m/s] and turn rate w [rad/s] (numbers or
    arrays of one shape), through ``robot``'s nominal wheel radius and track width (default: the default
    robot's)."""
    desc = describe(DEFAULT_ROBOT) if robot is None else robot
    radius, track = desc.wheel_radius, desc.track_width
    return (u - 0.5 * track * w) / radius, (u + 0.5 * track * w) / radius


@dataclass(frozen=True)
class RobotDescription:
    """A robot's nominal parameters in SI units, read from its compiled model by :func:`describe`.

    Attributes:
        name: The MJCF's model name.
        wheel_radius: Radius of the wheels' contact geoms [m].
        track_width: Between the wheels' contact points [m].
        chassis_mass: [kg].
        chassis_yaw_inertia: About the chassis' centre of mass, vertical axis [kg m^2].
        com_offset: Chassis centre of mass along x from the axle [m] (negative: behind it).
        com_height: Height of the whole robot's centre of mass above the floor at rest [m].
        castor_offset: Castor contact behind the axle [m]; nominally it carries no friction force.
        wheel_mass: One wheel [kg].
        wheel_spin_inertia: One wheel about its axle, with the joint armature [kg m^2].
        wheel_yaw_inertia: One wheel about its vertical axis [kg m^2].
        wheel_armature: Armature (reflected rotor inertia) of a wheel joint [kg m^2].
        wheel_damping: Viscous damping of a wheel joint [N m s/rad].
        torque_limit: Per wheel: the actuators' force range [N m].
        speed_limit: Per wheel: the actuators' control range (largest wheel-speed target) [rad/s].
        kv: Velocity-loop gain of the wheel actuators [N m s/rad].
        friction: Wheel-floor sliding friction coefficient [-].
        gravity: [m/s^2].
    """

    name: str
    wheel_radius: float
    track_width: float
    chassis_mass: float
    chassis_yaw_inertia: float
    com_offset: float
    com_height: float
    castor_offset: float
    wheel_mass: float
    wheel_spin_inertia: float
    wheel_yaw_inertia: float
    wheel_armature: float
    wheel_damping: float
    torque_limit: float
    speed_limit: float
    kv: float
    friction: float
    gravity: float

    def as_dict(self) -> dict[str, float | str]:
        """The parameters by field name, as metrics.json's ``robot`` records them."""
        return dataclasses.asdict(self)


def shipped_robots() -> dict[str, Path]:
    """The shipped robots' MJCF files (mjcf/<name>.xml), by name, sorted."""
    return {p.stem: p for p in sorted(MJCF_DIR.glob("*.xml")) if p.stem not in NOT_ROBOTS}


def is_path(robot: str) -> bool:
    """Whether ``plant.robot`` names a file (it has a folder or an .xml suffix) rather than a shipped robot."""
    return "/" in robot or "\\" in robot or robot.lower().endswith(".xml")


def robot_file(robot: str | Path, folder: Path | None = None) -> Path:
    """The MJCF file of a shipped robot's name or of a path (relative paths against ``folder``, default the
    working folder), resolved.

    Raises:
        RobotError: an unknown name (listing the shipped ones), or a file that does not exist.
    """
    text = str(robot)
    if not isinstance(robot, Path) and not is_path(text):
        shipped = shipped_robots()
        if text not in shipped:
            raise RobotError(
                f"unknown robot {text!r}; shipped robots: {', '.join(shipped)} (or a path to a robot MJCF file)"
            )
        return shipped[text]
    path = Path(text).expanduser()
    if not path.is_absolute() and folder is not None:
        path = folder / path
    path = path.resolve()
    if not path.is_file():
        raise RobotError(f"robot file not found: {path}")
    return path


def describe(robot: str | Path = DEFAULT_ROBOT) -> RobotDescription:
    """The nominal parameters of a robot (a shipped robot's name or an MJCF path), read from its compiled model;
    cached per resolved file and version on disk.

    Raises:
        RobotError: the robot is unknown, its file is missing or does not compile, or it breaks the naming
            convention (the message names the missing element).
    """
    path = robot_file(robot)
    return _describe(str(path), path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=16)
def _describe(path: str, version: int) -> RobotDescription:
    """:func:`describe` of a resolved file; ``version`` (its modification time) only keys the cache."""
    try:
        model = mujoco.MjModel.from_xml_path(path)
    except ValueError as exc:
        message = " ".join(str(exc).split())
        raise RobotError(f"robot file {path} does not compile: {message}") from None
    try:
        desc = read_description(model)
    except RobotError as exc:
        raise RobotError(f"robot file {path} breaks the naming convention (mjcf/README.md): {exc}") from None
    check_rests_on_floor(path, desc)
    return desc


def _find(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, what: str) -> int:
    index = mujoco.mj_name2id(model, kind, name)
    if index < 0:
        raise RobotError(f"no {what} named {name!r}")
    return int(index)


def _local_inertia(model: mujoco.MjModel, body: int) -> np.ndarray:
    """A body's inertia matrix about its centre of mass in its own frame [kg m^2] (from principal axes)."""
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, model.body_iquat[body])
    R = flat.reshape(3, 3)
    return (R * model.body_inertia[body]) @ R.T


def check_convention(model: mujoco.MjModel) -> None:
    """Raise :class:`RobotError` naming the first element of the naming convention (mjcf/README.md) the
    compiled model lacks or gets wrong."""
    body, joint, geom, actuator = (
        mujoco.mjtObj.mjOBJ_BODY,
        mujoco.mjtObj.mjOBJ_JOINT,
        mujoco.mjtObj.mjOBJ_GEOM,
        mujoco.mjtObj.mjOBJ_ACTUATOR,
    )
    chassis = _find(model, body, CHASSIS, "body")
    if model.body_parentid[chassis] != 0:
        raise RobotError(f"body {CHASSIS!r} must be a child of the world body")
    if model.njnt < 1 or model.jnt_bodyid[0] != chassis or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise RobotError(f"the first joint must be a free joint of body {CHASSIS!r}")
    for k, side in enumerate(WHEELS):
        name = f"{side}_wheel"
        wheel = _find(model, body, name, "body")
        if model.body_parentid[wheel] != chassis:
            raise RobotError(f"body {name!r} must be a child of body {CHASSIS!r}")
        j = _find(model, joint, name, "joint")
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or model.jnt_bodyid[j] != wheel:
            raise RobotError(f"joint {name!r} must be a hinge of body {name!r}")
        if j != k + 1:
            raise RobotError(f"joint {name!r} must be joint {k + 1} (after the free joint; left, then right)")
        if not np.allclose(np.abs(model.jnt_axis[j]), [0.0, 1.0, 0.0]):
            raise RobotError(f"joint {name!r} must turn about the wheel body's y axis, got {model.jnt_axis[j]}")
        g = _find(model, geom, f"{name}_collision", "geom")
        if model.geom_bodyid[g] != wheel:
            raise RobotError(f"geom {name + '_collision'!r} must be on body {name!r}")
        a = _find(model, actuator, name, "actuator")
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or model.actuator_trnid[a, 0] != j:
            raise RobotError(f"actuator {name!r} must drive joint {name!r}")
        velocity = (
            model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
            and model.actuator_gainprm[a, 0] > 0
            and model.actuator_biasprm[a, 2] == -model.actuator_gainprm[a, 0]
        )
        if not velocity:
            raise RobotError(f"actuator {name!r} must be a <velocity> actuator with kv > 0")
        if not (model.actuator_forcelimited[a] and model.actuator_ctrllimited[a]):
            raise RobotError(f"actuator {name!r} needs a forcerange (torque limit) and a ctrlrange (speed limit)")
    if model.njnt != 3:
        raise RobotError(f"the robot must have exactly 3 joints (free, left_wheel, right_wheel), got {model.njnt}")
    castor = _find(model, geom, CASTOR_GEOM, "geom")
    if model.geom_bodyid[castor] != chassis:
        raise RobotError(f"geom {CASTOR_GEOM!r} must be on body {CHASSIS!r}")
    left, right = (model.body(f"{s}_wheel") for s in WHEELS)
    if not left.pos[1] > right.pos[1]:
        raise RobotError("body 'left_wheel' must be at +y of body 'right_wheel'")
    if left.pos[0] != right.pos[0] or left.pos[2] != right.pos[2]:
        raise RobotError("bodies 'left_wheel' and 'right_wheel' must be on one axle (same x and z)")
    for field in ("geom_size", "geom_friction"):
        values = getattr(model, field)
        a, b = (values[model.geom(f"{s}_wheel_collision").id] for s in WHEELS)
        if a[0] != b[0]:
            raise RobotError(f"the wheels' contact geoms must be alike ({field}: {a[0]} and {b[0]})")
    for field in ("actuator_gainprm", "actuator_forcerange", "actuator_ctrlrange"):
        values = getattr(model, field)
        a, b = (values[model.actuator(f"{s}_wheel").id] for s in WHEELS)
        if not np.array_equal(a, b):
            raise RobotError(f"the wheels' actuators must be alike ({field})")


REST_TOLERANCE = 1e-3
"""How far [m] a wheel's or the castor's contact geom may be from the floor, above it or sunk into it, with the
robot at its resting pose (:func:`floor_clearances`). 1 mm: several times what a contact settles under its load
(0.14 mm on diffdrive), the rounding of a hand-written MJCF, and 0.6 degrees of pitch over a 0.1 m castor offset;
a castor floating by 2 cm (11 degrees) is a mistake, not a tolerance."""
CONTACT_GEOMS = (*(f"{side}_wheel_collision" for side in WHEELS), CASTOR_GEOM)
"""The geoms that carry the robot on the floor: the wheels', then the castor's."""


def rest_data(path: str | Path) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The robot on the floor (the plant's scene, :func:`nlmpc_mj.plants.model.scene_spec`, nominal) at its
    resting pose, placed as :class:`nlmpc_mj.plants.mujoco_plant.MujocoPlant` starts it: the ``home`` keyframe
    if there is one, then the chassis upright with its frame at the wheel radius above the floor (the x, y and
    heading of ``initial_state`` do not change a distance to a flat floor). Kinematics only, nothing stepped."""
    from nlmpc_mj.plants.model import scene_spec  # the plant's scene, so that the check measures what runs

    model = scene_spec(path).compile()
    data = mujoco.MjData(model)
    home = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if home >= 0:
        mujoco.mj_resetDataKeyframe(model, data, home)
    radius = np.mean([model.geom_size[model.geom(name).id, 0] for name in CONTACT_GEOMS[:2]])  # as the plant
    data.qpos[:3] = [0.0, 0.0, radius]
    data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_kinematics(model, data)
    return model, data


def floor_clearances(path: str | Path) -> dict[str, float]:
    """Each contact geom's (:data:`CONTACT_GEOMS`) signed distance to the floor at rest (:func:`rest_data`) in
    [m], by MuJoCo's own collision test (mj_geomDistance): positive above the floor, negative sunk into it; inf
    for a geom whose contype and conaffinity never let it touch the floor."""
    model, data = rest_data(path)
    floor = _floor_geom(model)
    clearances = {}
    for name in CONTACT_GEOMS:
        geom = model.geom(name).id
        collides = (model.geom_contype[geom] & model.geom_conaffinity[floor]) or (
            model.geom_contype[floor] & model.geom_conaffinity[geom]
        )
        gap = mujoco.mj_geomDistance(model, data, geom, floor, 10.0, None) if collides else np.inf
        clearances[name] = float(gap)
    return clearances


def _floor_geom(model: mujoco.MjModel) -> int:
    """mjcf/floor.xml's floor in a scene: "floor", or its attach-prefixed name where the robot has a "floor"."""
    for name in ("scene_floor", "floor"):
        index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if index >= 0 and model.geom_bodyid[index] == 0 and model.geom_type[index] == mujoco.mjtGeom.mjGEOM_PLANE:
            return int(index)
    raise RobotError("the floor (mjcf/floor.xml) has no plane geom named 'floor'")


def check_rests_on_floor(path: str | Path, desc: RobotDescription) -> None:
    """Raise :class:`RobotError` (one line: the file, the geom and the gap in [mm]) unless both wheels and the
    castor touch the floor at rest, within :data:`REST_TOLERANCE`. A wheel off the floor cannot drive; a castor
    above it lets the chassis tip onto it at the start, and one sunk into it is pushed out as the run starts:
    either way the robot does not rest as its description (castor load, centre-of-mass height, the "robot"
    limits) assumes."""
    for name, gap in floor_clearances(path).items():
        part = "the castor" if name == CASTOR_GEOM else "a wheel"
        if not np.isfinite(gap):
            problem = "never touches the floor (its contype and conaffinity exclude the floor's)"
        elif gap > REST_TOLERANCE:
            problem = f"is {gap * 1e3:.1f} mm above the floor at rest"
        elif gap < -REST_TOLERANCE:
            problem = f"is sunk {-gap * 1e3:.1f} mm into the floor at rest"
        else:
            continue
        raise RobotError(
            f"robot file {path}: geom {name!r} ({part}) {problem}, with the chassis frame at the wheel radius "
            f"({desc.wheel_radius:g} m) above it; wheels and castor must touch the floor within "
            f"{REST_TOLERANCE * 1e3:g} mm (mjcf/README.md)"
        )


def read_description(model: mujoco.MjModel) -> RobotDescription:
    """The :class:`RobotDescription` of a compiled robot model that follows the naming convention.

    Geometry is relative to the axle (the wheel bodies' common x and z in the chassis frame); the chassis frame
    rests at the wheel radius above the floor.
    """
    check_convention(model)
    chassis = model.body(CHASSIS).id
    left, right = (model.body(f"{s}_wheel").id for s in WHEELS)
    joint = model.joint("left_wheel")
    act = model.actuator("left_wheel").id
    radius = float(model.geom_size[model.geom("left_wheel_collision").id, 0])
    axle_x, axle_z = float(model.body_pos[left, 0]), float(model.body_pos[left, 2])
    chassis_mass, wheel_mass = float(model.body_mass[chassis]), float(model.body_mass[left])
    wheel_inertia = _local_inertia(model, left)
    dof = joint.dofadr[0]
    # The whole robot's centre of mass above the axle: chassis at its inertial offset, wheels at theirs.
    moment = chassis_mass * (model.body_ipos[chassis, 2] - axle_z) + wheel_mass * (
        model.body_ipos[left, 2] + model.body_ipos[right, 2]
    )
    return RobotDescription(
        name=model.names.split(b"\0", 1)[0].decode(),
        wheel_radius=radius,
        track_width=float(model.body_pos[left, 1] - model.body_pos[right, 1]),
        chassis_mass=chassis_mass,
        chassis_yaw_inertia=float(_local_inertia(model, chassis)[2, 2]),
        com_offset=float(model.body_ipos[chassis, 0] - axle_x),
        com_height=radius + float(moment / (chassis_mass + 2 * wheel_mass)),
        castor_offset=float(axle_x - model.geom_pos[model.geom(CASTOR_GEOM).id, 0]),
        wheel_mass=wheel_mass,
        wheel_spin_inertia=float(wheel_inertia[1, 1] + model.dof_armature[dof]),
        wheel_yaw_inertia=float(wheel_inertia[2, 2]),
        wheel_armature=float(model.dof_armature[dof]),
        wheel_damping=float(model.dof_damping[dof]),
        torque_limit=float(model.actuator_forcerange[act, 1]),
        speed_limit=float(model.actuator_ctrlrange[act, 1]),
        kv=float(model.actuator_gainprm[act, 0]),
        friction=float(model.geom_friction[model.geom("left_wheel_collision").id, 0]),
        gravity=float(np.linalg.norm(model.opt.gravity)),
    )


SETTLING_TIME_CONSTANTS = 3.0
"""Time constants of the velocity loop a step needs after its torque-saturated ramp: to 5% of the error the
ramp ends with (torque_limit / kv of wheel speed)."""
SHARES = (1 / 3, 1 / 3, 1 / 3)
"""Shares of each wheel's friction (and, for the first two, its torque) given to forward acceleration, yaw
acceleration and lateral acceleration [-]. The three demands add on the inner wheel (friction per unit of
each is linear, so the fractions of the three limits sum), none is preferred, and they sum to 1: with all
three at their bounds at once the wheel's grip is used, not exceeded."""


@dataclass(frozen=True)
class RobotLimits:
    """What a robot can do, derived from its :class:`RobotDescription` by :func:`derive_limits`.

    A step of a velocity target saturates the proportional wheel loop at full torque (every step above
    torque_limit / kv of wheel speed does), for a ramp, after which the loop settles exponentially. So a
    rate bound cannot lower the peak torque of a step, only how long it lasts: the bounds give the ramp
    ``sample_share`` of the sample (the rest is for settling), and in it u, w and the turn draw
    :data:`SHARES` of the wheels' friction and torque.

    Attributes:
        mass: Whole robot [kg].
        forward_mass: M + 2 I_spin / r^2, the mass the wheels' torque accelerates [kg].
        yaw_inertia: About the axle midpoint: chassis (parallel axis), wheels, and their spin [kg m^2].
        wheel_load_share: Share of the weight on the wheels at rest [-].
        forward_accel_torque: 2 tau / (r M_eff) [m/s^2].
        forward_accel_grip: mu g share, less the load forward acceleration moves to the castor [m/s^2].
        yaw_accel_torque: tau b / (r I_z_eff) [rad/s^2].
        yaw_accel_grip: Where one wheel's friction runs out: its drive force plus all of the chassis'
            lateral force, on its load less the roll transfer [rad/s^2].
        lateral_accel_grip: u w at which the inner wheel skids in a steady turn [m/s^2].
        forward_time_constant: M_eff r^2 / (2 kv), of the velocity loop in u [s].
        yaw_time_constant: 2 I_z_eff r^2 / (kv b^2), of the velocity loop in w [s].
        shares: :data:`SHARES` (forward, yaw, lateral) [-].
    """

    mass: float
    forward_mass: float
    yaw_inertia: float
    wheel_load_share: float
    forward_accel_torque: float
    forward_accel_grip: float
    yaw_accel_torque: float
    yaw_accel_grip: float
    lateral_accel_grip: float
    forward_time_constant: float
    yaw_time_constant: float
    shares: tuple[float, float, float] = SHARES

    @property
    def forward_accel(self) -> float:
        """Largest forward acceleration [m/s^2]: the lower of torque and grip."""
        return min(self.forward_accel_torque, self.forward_accel_grip)

    @property
    def yaw_accel(self) -> float:
        """Largest yaw acceleration [rad/s^2]: the lower of torque and grip."""
        return min(self.yaw_accel_torque, self.yaw_accel_grip)

    @property
    def settling_time(self) -> float:
        """Time [s] the velocity loop needs after a saturated ramp: SETTLING_TIME_CONSTANTS of the slower mode."""
        return SETTLING_TIME_CONSTANTS * max(self.forward_time_constant, self.yaw_time_constant)

    def sample_share(self, dt: float) -> float:
        """Share of a sample of ``dt`` [s] the saturated ramp may take: what settling leaves, >= 0."""
        return max(0.0, 1.0 - self.settling_time / dt)

    def du_max(self, dt: float) -> tuple[float, float]:
        """Input-rate bounds per sample of ``dt`` [s]: (|du| [m/s], |dw| [rad/s])."""
        ramp = self.sample_share(dt) * dt
        return self.shares[0] * self.forward_accel * ramp, self.shares[1] * self.yaw_accel * ramp

    @property
    def lateral_accel_max(self) -> float:
        """Bound on |u w| [m/s^2]: the lateral share of the steady-turn grip."""
        return self.shares[2] * self.lateral_accel_grip


def derive_limits(desc: RobotDescription) -> RobotLimits:
    """The limits of a robot from its description (rigid bodies, point contacts, Coulomb friction).

    Geometry: wheel contacts under the axle (x = 0), castor at x = -castor_offset, every centre of mass at
    com_height. The castor bears load but no friction force, so the wheels carry every horizontal force.
    """
    r, b, mu, g = desc.wheel_radius, desc.track_width, desc.friction, desc.gravity
    m_c, d, h = desc.chassis_mass, -desc.com_offset, desc.com_height
    mass = m_c + 2 * desc.wheel_mass
    x_com = -m_c * d / mass  # the wheels' centres are on the axle
    share = 1.0 + x_com / desc.castor_offset  # moments about the wheel contacts
    wheel_load = share * mass * g
    tau, spin = desc.torque_limit, desc.wheel_spin_inertia

    forward_mass = mass + 2 * spin / r**2
    # Accelerating forward moves load to the castor (pitch balance about the wheel contacts):
    # N_castor L = M g |x_com| + (M h + 2 I_spin / r) a, and the wheels' friction mu N_w must give M a.
    transfer = (mass * h + 2 * spin / r) / (mass * desc.castor_offset)
    forward_accel_grip = mu * g * share / (1.0 + mu * transfer)

    body_yaw = desc.chassis_yaw_inertia + m_c * d**2 + 2 * (desc.wheel_yaw_inertia + desc.wheel_mass * (b / 2) ** 2)
    yaw_inertia = body_yaw + spin * b**2 / (2 * r**2)
    # Per unit yaw acceleration, on one wheel: its drive force (body_yaw / b), the lateral force that swings
    # the chassis' centre of mass (m_c d; all of it, as the split between the wheels is statically
    # indeterminate), and mu times the load that lateral force moves off it (m_c d h / b).
    yaw_accel_grip = (mu * wheel_load / 2) / (body_yaw / b + m_c * d + mu * m_c * d * h / b)

    # Steady turn at a = u w: a lateral force M a shared by the wheels, a differential drive force of
    # 2 m_c d a / b that holds the yaw rate against it (the castor takes no side force), and M a h / b of
    # load moved to the outer wheel. The inner wheel skids first.
    lateral_accel_grip = (mu * wheel_load / 2) / (mass / 2 + m_c * d / b + mu * mass * h / b)

    return RobotLimits(
        mass=mass,
        forward_mass=forward_mass,
        yaw_inertia=yaw_inertia,
        wheel_load_share=share,
        forward_accel_torque=2 * tau / (r * forward_mass),
        forward_accel_grip=forward_accel_grip,
        yaw_accel_torque=tau * b / (r * yaw_inertia),
        yaw_accel_grip=yaw_accel_grip,
        lateral_accel_grip=lateral_accel_grip,
        forward_time_constant=forward_mass * r**2 / (2 * desc.kv),
        yaw_time_constant=2 * yaw_inertia * r**2 / (desc.kv * b**2),
    )


def limits(robot: str | Path = DEFAULT_ROBOT) -> RobotLimits:
    """The limits of a robot (a shipped robot's name or an MJCF path): :func:`derive_limits` of :func:`describe`.

    Raises:
        RobotError: the robot cannot be described.
    """
    return derive_limits(describe(robot))
