"""Experiment configs: frozen dataclasses, one per component, with their defaults and documentation.

Configs are data (TOML). They are parsed and validated once, in :mod:`nlmpc_mj.config.load` (variants of a
config: :mod:`nlmpc_mj.config.variants`); every other module receives these dataclasses and may trust them.
The controllers' options classes are in :mod:`nlmpc_mj.config.options` (re-exported here).

These are the resolved types: a default that depends on other keys (the controller's ``dt`` and
``control_horizon``, the plant's ``timestep``) has no default here, and the loader fills it in before it
builds the dataclass; so does a word that the loader resolves to a number (``du_max = "robot"``). A
``None`` left in a type means what its doc says (no bound, nominal friction...), never "not resolved yet".
Built by hand, those fields are required keyword arguments.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from nlmpc_mj.config.options import (
    FEEDBACK_TYPES,
    MPC_TYPES,
    AstolfiConfig,
    ControllerConfig,
    ControllerOptions,
    ControllerType,
    Discretisation,
    FeedbackLawOptions,
    LinearisedConfig,
    Matrix,
    MpcOptions,
    Params,
    PluginConfig,
    PredictionModel,
    QpSolverName,
    SamsonConfig,
    SolverName,
    Transcription,
    doc,
)
from nlmpc_mj.config.origin import Provenance

__all__ = [
    "ESTIMATED_PARAMETERS",
    "ESTIMATOR_CLASSES",
    "FEEDBACK_TYPES",
    "MPC_TYPES",
    "REFERENCE_TYPES",
    "AstolfiConfig",
    "CircleReference",
    "ControllerConfig",
    "ControllerOptions",
    "ControllerType",
    "Discretisation",
    "EkfConfig",
    "EstimatorConfig",
    "ExperimentConfig",
    "FeedbackLawOptions",
    "FigureEightReference",
    "Integrator",
    "LinearisedConfig",
    "Matrix",
    "MheConfig",
    "MismatchConfig",
    "MpcOptions",
    "Params",
    "PlantConfig",
    "PluginConfig",
    "PredictionModel",
    "Provenance",
    "PushConfig",
    "QpSolverName",
    "ReferenceConfig",
    "SamsonConfig",
    "SetpointReference",
    "SolverName",
    "Transcription",
    "VelocityReference",
    "doc",
]


@dataclass(frozen=True)
class SetpointReference:
    """A constant pose to stabilise."""

    type: Literal["setpoint"] = "setpoint"
    pose: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata=doc("[x, y, theta] in [m, m, rad]."))


@dataclass(frozen=True)
class CircleReference:
    """The paper's circle (8): constant u_r, w_r from a start pose."""

    type: Literal["circle"] = "circle"
    radius: float = field(default=0.2, metadata=doc("Radius in [m].", positive=True))
    period: float = field(default=10.0, metadata=doc("Time of one lap in [s].", positive=True))
    start: tuple[float, float, float] = field(default=(0.0, 0.2, 0.0), metadata=doc("Pose at t = 0, [m, m, rad]."))
    direction: Literal["ccw", "cw"] = field(default="ccw", metadata=doc("Sense of rotation."))


@dataclass(frozen=True)
class FigureEightReference:
    """A lemniscate of Gerono, x = a sin(wt), y = (a/2) sin(2wt), through the start position."""

    type: Literal["figure_eight"] = "figure_eight"
    size: float = field(default=0.5, metadata=doc("Half-width a in [m].", positive=True))
    period: float = field(default=20.0, metadata=doc("Time of one figure in [s].", positive=True))
    centre: tuple[float, float] = field(default=(0.0, 0.0), metadata=doc("Crossing point [m]."))


@dataclass(frozen=True)
class VelocityReference:
    """Any reference given by u_r(t), w_r(t): expressions in t, integrated from a start pose."""

    type: Literal["velocity"] = "velocity"
    u_r: str = field(default="0.2", metadata=doc("u_r(t) in [m/s], e.g. '0.2'.", expression=True))
    w_r: str = field(default="0.5*sin(0.5*t)", metadata=doc("w_r(t) in [rad/s].", expression=True))
    start: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata=doc("Pose at t = 0, [m, m, rad]."))


ReferenceConfig = SetpointReference | CircleReference | FigureEightReference | VelocityReference
REFERENCE_TYPES: dict[str, type] = {
    "setpoint": SetpointReference,
    "circle": CircleReference,
    "figure_eight": FigureEightReference,
    "velocity": VelocityReference,
}


@dataclass(frozen=True)
class PushConfig:
    """An external force on the chassis, constant over a time window (world frame)."""

    time: float = field(default=1.0, metadata=doc("Start time in [s].", minimum=0.0))
    force: tuple[float, float] = field(default=(5.0, 0.0), metadata=doc("[fx, fy] in [N], world frame."))
    duration: float = field(default=0.1, metadata=doc("How long it acts in [s].", positive=True))


@dataclass(frozen=True)
class MismatchConfig:
    """How the plant differs from the controller's nominal kinematic model. Defaults: no mismatch."""

    wheel_radius_left_scale: float = field(
        default=1.0, metadata=doc("True left wheel radius / nominal (both plants).", positive=True)
    )
    wheel_radius_right_scale: float = field(
        default=1.0, metadata=doc("True right wheel radius / nominal (both plants).", positive=True)
    )
    track_width_scale: float = field(
        default=1.0, metadata=doc("True track width / nominal (both plants).", positive=True)
    )
    actuator_kv_scale: float = field(
        default=1.0,
        metadata=doc("Velocity-actuator gain kv / nominal (lower: slower loop).", positive=True, mujoco=True),
    )
    wheel_torque_limit: float | None = field(
        default=None, metadata=doc("Wheel torque limit in [N m] (default: nominal).", positive=True, mujoco=True)
    )
    chassis_mass_scale: float = field(
        default=1.0, metadata=doc("Chassis mass / nominal; inertia scales with it.", positive=True, mujoco=True)
    )
    com_offset: tuple[float, float] = field(
        default=(0.0, 0.0), metadata=doc("Chassis centre-of-mass shift [x, y] in [m].", mujoco=True)
    )
    wheel_friction: tuple[float, float, float] | None = field(
        default=None,
        metadata=doc("Wheel friction [sliding, torsional, rolling] (default: nominal).", minimum=0.0, mujoco=True),
    )
    castor_friction: tuple[float, float, float] | None = field(
        default=None,
        metadata=doc(
            "Castor friction [sliding, torsional, rolling] (default: frictionless).", minimum=0.0, mujoco=True
        ),
    )
    floor_slope: float = field(
        default=0.0, metadata=doc("Floor slope in [deg], downhill towards +x.", mujoco=True, bound=30.0)
    )
    sensor_noise_std: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata=doc("Gaussian measurement noise std [m, m, rad].", minimum=0.0)
    )
    measurement_delay: float = field(default=0.0, metadata=doc("Age of the measured pose in [s].", minimum=0.0))
    encoder_noise_std: float = field(
        default=0.0,
        metadata=doc(
            "Gaussian noise of each wheel encoder's speed in [rad/s] (the odometry an estimator reads).", minimum=0.0
        ),
    )
    actuation_delay: float = field(
        default=0.0,
        metadata=doc("Delay of the wheel-speed targets in [s] (MuJoCo actuator delay).", minimum=0.0, mujoco=True),
    )
    computation_delay: float | Literal["measured"] = field(
        default=0.0,
        metadata=doc("Delay in [s] before a new input applies, or 'measured': the solve's own wall time.", minimum=0.0),
    )
    push: PushConfig | None = field(default=None, metadata=doc("An external force impulse on the chassis."))


Integrator = Literal["implicitfast", "implicit", "RK4", "Euler"]
"""MuJoCo's integrators a config may name, as MJCF's ``<option integrator>`` spells them."""


@dataclass(frozen=True)
class PlantConfig:
    """The simulated robot the controller drives."""

    type: str = field(
        default="kinematic",
        metadata=doc(
            "kinematic: the exact unicycle with zero-order hold; mujoco: the MJCF robot; or a name an installed "
            "package registers (entry-point group nlmpc_mj.plants; docs/plugins.md).",
            registry="plant name",
        ),
    )
    timestep: float = field(
        kw_only=True,
        metadata=doc("Plant step in [s]. Default: 0.001 (either plant).", positive=True),
    )
    integrator: Integrator = field(
        default="implicitfast",
        metadata=doc(
            "MuJoCo's integrator (mjOption.integrator), in place of the robot MJCF's: implicitfast (the shipped "
            "robots'), implicit, RK4 or Euler (docs/mujoco_plant.md#time-step).",
            mujoco=True,
        ),
    )
    robot: str = field(
        default="diffdrive",
        metadata=doc(
            "The robot: a shipped robot's name (diffdrive, turtlebot3_burger; mjcf/) or a path to a robot MJCF "
            "that follows mjcf/README.md's naming convention, relative to the config file's folder (to the "
            "working folder when a --set gives it, to the sweep file's when a sweep's table does), resolved to an "
            "absolute path at load time. The MuJoCo plant simulates it; its nominal wheel radius and track width "
            "map (u, w) to wheel speeds, and 'robot' limits are its."
        ),
    )
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)


ESTIMATED_PARAMETERS = ("wheel_radius_left_scale", "wheel_radius_right_scale", "track_width_scale")
"""The model parameters an estimator can estimate with the state: true / nominal, as the mismatch keys."""


@dataclass(frozen=True)
class EstimatorConfig:
    """State estimation: fuse the measured pose (noisy, delayed) with odometry (docs/estimation.md). These are
    the keys every estimator has (all that type = "none" has); the type's registry entry names its options
    class (nlmpc_mj.estimation.ESTIMATORS), which adds its own keys.

    Odometry is the wheel encoders on the MuJoCo plant (with plant.mismatch.encoder_noise_std), the applied
    input on the kinematic plant. The noise settings are the estimator's beliefs; it never reads the plant's
    true mismatch.
    """

    type: str = field(
        default="none",
        metadata=doc(
            "none: the controller sees the measurement; ekf: the extended Kalman filter; mhe: the moving-horizon "
            "estimator. It chooses the other keys of [estimator].",
            registry="estimator name",
            plugins=False,
        ),
    )
    measurement_std: tuple[float, float, float] = field(
        default=(0.005, 0.005, 0.01),
        metadata=doc("Assumed std of the measured pose [m, m, rad].", positive=True, bound=10.0),
    )
    encoder_std: float = field(
        default=0.1, metadata=doc("Assumed std of each wheel's encoder speed in [rad/s].", minimum=0.0, bound=1000.0)
    )
    process_std: tuple[float, float, float] = field(
        default=(0.002, 0.002, 0.004),
        metadata=doc(
            "Motion odometry does not explain (slip, lag), as a random walk: [m, m, rad] per sqrt(s).",
            minimum=0.0,
            bound=10.0,
        ),
    )
    initial_std: tuple[float, float, float] = field(
        default=(0.01, 0.01, 0.02),
        metadata=doc("Std of the first estimate about the first measurement [m, m, rad].", positive=True, bound=10.0),
    )
    estimate: tuple[str, ...] = field(
        default=(),
        metadata=doc(
            "Model parameters estimated with the state (online adaptation), of "
            + ", ".join(ESTIMATED_PARAMETERS)
            + "; the NLMPC's prediction model uses the estimates.",
            strings=True,
        ),
    )
    parameter_std: float = field(
        default=0.002,
        metadata=doc("Random walk of each estimated parameter, per sqrt(s) [-].", minimum=0.0, bound=1.0),
    )
    initial_parameter_std: float = field(
        default=0.05, metadata=doc("Std of each parameter's first estimate (1, nominal) [-].", positive=True, bound=1.0)
    )


@dataclass(frozen=True)
class EkfConfig(EstimatorConfig):
    """The extended Kalman filter: the keys every estimator has, none of its own (its slip gate is a constant,
    the 99% point of the chi-square distribution with 3 degrees of freedom; docs/estimation.md)."""

    type: str = field(default="ekf", metadata=doc("ekf (see estimator.type)."))


@dataclass(frozen=True)
class MheConfig(EstimatorConfig):
    """The moving-horizon estimator: the keys every estimator has, and its window."""

    type: str = field(default="mhe", metadata=doc("mhe (see estimator.type)."))
    horizon: int = field(default=10, metadata=doc("The window, in control samples.", minimum=1))


ESTIMATOR_CLASSES: tuple[type[EstimatorConfig], ...] = (EstimatorConfig, EkfConfig, MheConfig)
"""Every estimator options class nlmpc-mj defines (a key of none of them is unknown for every type)."""


@dataclass(frozen=True)
class ExperimentConfig:
    """One closed-loop experiment: plant, controller, reference, initial condition and duration."""

    name: str = field(default="experiment", metadata=doc("Experiment name (default: file stem)."))
    description: str = field(default="", metadata=doc("One line on what the experiment shows."))
    duration: float = field(default=10.0, metadata=doc("Simulated time in [s].", positive=True))
    initial_state: tuple[float, float, float] = field(
        default=(-0.5, 0.5, 1.0), metadata=doc("[x, y, theta] at t = 0, [m, m, rad].")
    )
    initial_input: tuple[float, float] = field(
        default=(0.1, 0.1), metadata=doc("u(k) before the first sample, [m/s, rad/s].")
    )
    seed: int = field(default=0, metadata=doc("Seed of every random draw of the run.", minimum=0))
    controller: ControllerOptions = field(
        kw_only=True,
        metadata=doc("The controller; its type chooses its options class (nlmpc_mj.config.options)."),
    )
    reference: ReferenceConfig = field(default_factory=SetpointReference)
    plant: PlantConfig = field(kw_only=True)
    estimator: EstimatorConfig = field(
        default_factory=EstimatorConfig,
        metadata=doc("The estimator; its type chooses its options class (EstimatorConfig, EkfConfig, MheConfig)."),
    )
    requirements: Params = field(
        default_factory=Params,
        metadata=doc(
            "What the run must do: name = STL formula over the run's signals, with always[a,b], eventually[a,b] "
            "and until[a,b] in [s] from the start (docs/requirements.md); metrics.json gives each one's robustness.",
            table=True,
        ),
    )
    provenance: Provenance = field(default_factory=Provenance, compare=False, repr=False, metadata={"internal": True})
    """Where each value came from (the file, a --set, a variant), for errors found after loading; not a key."""

    @property
    def control_dt(self) -> float:
        """The controller's sample time in [s] (``controller.dt``)."""
        return self.controller.dt
