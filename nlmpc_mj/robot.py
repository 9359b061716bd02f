"""The robot's nominal physical parameters: the one source of truth the MJCF is checked against.

The controller's model needs only the wheel radius and the track width (to turn (u, w) into wheel
speeds); the rest documents mjcf/diffdrive.xml, and tests/test_robot.py checks the compiled model
against every value here.
"""

from __future__ import annotations

from pathlib import Path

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
"""Actuator force range in [N m], below the friction limit mu N r = 0.19 N m per wheel (65% of the weight)."""
WHEEL_SPEED_LIMIT = 70.0
"""Actuator ctrlrange in [rad/s]: |u| = 2 with |w| = 3 needs (2 + 3 * 0.075) / 0.035 = 63.6 rad/s."""
CASTOR_OFFSET = 0.1
"""Castor distance behind the axle in [m]."""
COM_OFFSET = -0.035
"""Chassis centre of mass along x from the axle in [m], at axle height: inside the support triangle, and far
enough back that full reverse torque (5.0 m/s^2) cannot tip it forward (that needs g * 0.035 / 0.035 = 9.8 m/s^2)."""


def _mjcf_dir() -> Path:
    packaged = Path(__file__).resolve().parent / "mjcf"
    return packaged if packaged.is_dir() else Path(__file__).resolve().parent.parent / "mjcf"


MJCF_DIR = _mjcf_dir()
"""mjcf/: inside the installed package, or beside it in a source checkout."""
SCENE = MJCF_DIR / "scene.xml"


def wheel_speeds(u: float, w: float, radius: float = WHEEL_RADIUS, track: float = TRACK_WIDTH) -> tuple[float, float]:
    """Left and right wheel speeds in [rad/s] for forward speed u [m/s] and turn rate w [rad/s]."""
    return (u - 0.5 * track * w) / radius, (u + 0.5 * track * w) / radius
