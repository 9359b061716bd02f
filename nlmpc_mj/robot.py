"""The robot's nominal physical parameters: the one source of truth the MJCF is checked against.

The controller's model needs only the wheel radius and the track width (to turn (u, w) into wheel
speeds); the rest documents mjcf/diffdrive.xml, and tests/test_robot.py checks the compiled model
against every value here. :func:`limits` derives from them what the robot can do per sample (input
rates, lateral acceleration); docs/robot_limits.md states the derivation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from nlmpc_mj.errors import NlmpcMjError

WHEEL_RADIUS = 0.035
"""Wheel radius in [m]."""
TRACK_WIDTH = 0.15
"""Distance between the wheels' contact points in [m]."""
CHASSIS_MASS = 1.5
"""Chassis mass in [kg] (a 0.20 x 0.16 x 0.05 m box)."""
WHEEL_MASS = 0.1
"""Mass of one wheel in [kg]."""
WHEEL_KV = 0.1
"""Velocity-actuator gain in [N m s/rad]: wheel-speed time constant about 11 ms with the robot's inertia."""
WHEEL_TORQUE_LIMIT = 0.15
"""Actuator force range in [N m], below the static friction limit mu N r = 0.20 N m per wheel (69% of the weight)."""
WHEEL_SPEED_LIMIT = 70.0
"""Actuator ctrlrange in [rad/s]: |u| = 2 with |w| = 3 needs (2 + 3 * 0.075) / 0.035 = 63.6 rad/s."""
CASTOR_OFFSET = 0.1
"""Castor distance behind the axle in [m]."""
COM_OFFSET = -0.035
"""Chassis centre of mass along x from the axle in [m], at axle height: inside the support triangle, and far
enough back that full reverse torque (5.0 m/s^2) cannot tip it forward (that needs g * 0.035 / 0.035 = 9.8 m/s^2)."""
CHASSIS_INERTIA = (0.003512, 0.005312, 0.008)
"""Chassis principal inertia about its centre of mass in [kg m^2] (x, y, z): a uniform 0.20 x 0.16 x 0.05 m box."""
WHEEL_INERTIA = (0.0000340, 0.0000613, 0.0000340)
"""Wheel principal inertia about its centre in [kg m^2] (x, y = axle, z): a uniform disc of the wheel radius."""
WHEEL_ARMATURE = 0.00001
"""Armature (reflected rotor inertia) of each wheel joint in [kg m^2]."""
WHEEL_DAMPING = 0.0001
"""Viscous damping of each wheel joint in [N m s/rad]."""
FRICTION = 1.0
"""Sliding friction coefficient of the wheels on the floor [-] (the castor is frictionless)."""
GRAVITY = 9.81
"""Gravitational acceleration in [m/s^2] (MuJoCo's default)."""


def _mjcf_dir() -> Path:
    packaged = Path(__file__).resolve().parent / "mjcf"
    return packaged if packaged.is_dir() else Path(__file__).resolve().parent.parent / "mjcf"


MJCF_DIR = _mjcf_dir()
"""mjcf/: inside the installed package, or beside it in a source checkout."""
SCENE = MJCF_DIR / "scene.xml"


Speed = TypeVar("Speed", float, np.ndarray)
"""A speed, or an array of speeds (elementwise)."""


def wheel_speeds(u: Speed, w: Speed, radius: float = WHEEL_RADIUS, track: float = TRACK_WIDTH) -> tuple[Speed, Speed]:
    """Left and right wheel speeds in [rad/s] for forward speed u [m/s] and turn rate w [rad/s] (numbers or
    arrays of one shape)."""
    return (u - 0.5 * track * w) / radius, (u + 0.5 * track * w) / radius


@dataclass(frozen=True)
class RobotDescription:
    """What the robot's limits are derived from, in SI units; :data:`NOMINAL` holds this robot's.

    Attributes:
        wheel_radius: [m].
        track_width: Between the wheels' contact points [m].
        chassis_mass: [kg].
        chassis_yaw_inertia: About the chassis' centre of mass [kg m^2].
        com_offset: Chassis centre of mass along x from the axle [m] (negative: behind it).
        com_height: Height of the centres of mass above the floor [m].
        castor_offset: Castor contact behind the axle [m]; it carries no friction force.
        wheel_mass: One wheel [kg].
        wheel_spin_inertia: One wheel about its axle, with the joint armature [kg m^2].
        wheel_yaw_inertia: One wheel about its vertical axis [kg m^2].
        torque_limit: Per wheel [N m].
        kv: Velocity-loop gain [N m s/rad].
        friction: Wheel-floor sliding friction coefficient [-].
        gravity: [m/s^2].
    """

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
    torque_limit: float
    kv: float
    friction: float
    gravity: float


NOMINAL = RobotDescription(
    wheel_radius=WHEEL_RADIUS,
    track_width=TRACK_WIDTH,
    chassis_mass=CHASSIS_MASS,
    chassis_yaw_inertia=CHASSIS_INERTIA[2],
    com_offset=COM_OFFSET,
    com_height=WHEEL_RADIUS,  # the chassis' centre of mass and the wheels' centres are at axle height
    castor_offset=CASTOR_OFFSET,
    wheel_mass=WHEEL_MASS,
    wheel_spin_inertia=WHEEL_INERTIA[1] + WHEEL_ARMATURE,
    wheel_yaw_inertia=WHEEL_INERTIA[2],
    torque_limit=WHEEL_TORQUE_LIMIT,
    kv=WHEEL_KV,
    friction=FRICTION,
    gravity=GRAVITY,
)
DESCRIPTION: RobotDescription | None = NOMINAL
"""The robot the controllers' "robot" limits refer to; None where its physical parameters are unknown."""

SETTLING_TIME_CONSTANTS = 3.0
"""Time constants of the velocity loop a step needs after its torque-saturated ramp: to 5% of the error the
ramp ends with (torque_limit / kv of wheel speed)."""
SHARES = (1 / 3, 1 / 3, 1 / 3)
"""Shares of each wheel's friction (and, for the first two, its torque) given to forward acceleration, yaw
acceleration and lateral acceleration [-]. The three demands add on the inner wheel (friction per unit of
each is linear, so the fractions of the three limits sum), none is preferred, and they sum to 1: with all
three at their bounds at once the wheel's grip is used, not exceeded."""


class RobotLimitsError(NlmpcMjError, LookupError):
    """The robot's limits cannot be derived: its description is missing."""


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


def limits() -> RobotLimits:
    """The limits of :data:`DESCRIPTION`, the robot the configs' "robot" refers to.

    Raises:
        RobotLimitsError: if the robot has no description.
    """
    if DESCRIPTION is None:
        raise RobotLimitsError("the robot's physical parameters (nlmpc_mj.robot.DESCRIPTION) are unknown")
    return derive_limits(DESCRIPTION)
