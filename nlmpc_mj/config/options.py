"""The controllers' options: one frozen dataclass per registered controller, sharing what they share.

``[controller]`` is read into the class of its ``type``: the registry entry of a shipped controller names
it (:mod:`nlmpc_mj.controllers`), and a plug-in or an installed package's controller gets
:class:`PluginConfig`. The hierarchy says what is shared:

- :class:`ControllerOptions`: every controller (the sample time, the input bounds, delay compensation);
- :class:`FeedbackLawOptions`: the paper's feedback laws (:class:`SamsonConfig`, :class:`AstolfiConfig`);
- :class:`MpcOptions`: criterion (5), its horizons and constraints, shared by the NLMPC
  (:class:`ControllerConfig`), the linearised MPC (:class:`LinearisedConfig`) and plug-ins
  (:class:`PluginConfig`, which may read them: the MPPI plug-in minimises criterion (5)).

The field metadata (:func:`doc`) is what the converter checks and what docs/config.md shows.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

Matrix = tuple[tuple[float, ...], ...]
"""A square matrix, row-major. TOML accepts a scalar (times identity), a diagonal or full rows."""

ControllerType = str
"""A registered controller name (nlmpc_mj.controllers.CONTROLLERS) or a ``module:attr`` plug-in."""
SolverName = Literal["sqp", "ipopt", "rti"]
QpSolverName = Literal["daqp", "qrqp"]
Transcription = Literal["single_shooting", "multiple_shooting"]
Discretisation = Literal["exact", "rk4"]
PredictionModel = Literal["kinematic", "dynamic"]

MPC_TYPES: tuple[ControllerType, ...] = ("nlmpc", "linearised")
"""The shipped predictive controllers: sampled at ``dt``, solving an optimisation."""
FEEDBACK_TYPES: tuple[ControllerType, ...] = ("samson", "astolfi")
"""The shipped feedback laws: sampled at the plant's step, stabilising a setpoint only."""


def doc(text: str, **extra: object) -> dict[str, object]:
    """Field metadata: the documentation string and validation hints used by the converter.

    The hints: ``positive`` (> 0), ``minimum`` (>=), ``bound`` (absolute value <=), each applied to every
    number of the value; ``interval`` (a [lower, upper] pair, lower < upper); ``matrix`` (n: a scalar, a
    diagonal or n rows of n in TOML) and ``psd`` (symmetric positive semi-definite); ``expression`` (a
    formula in t, :mod:`nlmpc_mj.config.expression`); ``mujoco`` (needs ``plant.type = "mujoco"`` when not
    nominal); ``words`` (strings the file may give instead of the value, which the loader resolves, so that
    they are not in the type); ``binds`` (a value other than the default is an error, not silently dropped,
    when ``controller.type`` switches to a controller without this key).
    """
    return {"doc": text, **extra}


def _eye(n: int, value: float) -> Matrix:
    return tuple(tuple(value if i == j else 0.0 for j in range(n)) for i in range(n))


class Params(Mapping[str, Any]):
    """A plug-in's validated ``[controller.params]``: plain TOML values (lists as tuples, tables as Params),
    immutable and hashable, so that a config pickles to workers that cannot import the plug-in yet.

    Args:
        values: The keyword arguments the plug-in is called with.
    """

    __slots__ = ("_items",)

    def __init__(self, values: Mapping[str, Any] | None = None) -> None:
        self._items = {k: freeze(v) for k, v in (values or {}).items()}

    def __getitem__(self, key: str) -> Any:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._items.items())))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Mapping) and dict(self._items) == dict(other)

    def __repr__(self) -> str:
        return f"Params({self._items!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (Params, (self._items,))


def freeze(value: Any) -> Any:
    """A TOML value made immutable: lists become tuples and tables :class:`Params`."""
    if isinstance(value, list | tuple):
        return tuple(freeze(v) for v in value)
    if isinstance(value, Mapping) and not isinstance(value, Params):
        return Params(value)
    return value


def thaw(value: Any) -> Any:
    """A frozen value as TOML gives it (tuples as lists, mappings as dicts): what the converter reads."""
    if isinstance(value, list | tuple):
        return [thaw(v) for v in value]
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    return value


@dataclass(frozen=True)
class ControllerOptions:
    """What every controller has: its sample time, the input bounds, and the delay compensation of its
    measurement (done by the loop's observer, in front of any controller)."""

    type: ControllerType = field(
        default="nlmpc",
        metadata=doc(
            "Which controller: nlmpc, linearised, samson, astolfi, a name an installed package registers "
            "(entry-point group nlmpc_mj.controllers), or 'module:attr', a plug-in called as "
            "attr(config, reference, **params) (docs/plugins.md). It chooses the other keys of [controller].",
            registry="controller name",
        ),
    )
    dt: float = field(
        kw_only=True,
        metadata=doc(
            "Sample time in [s]. Default: the plant timestep for feedback laws, 0.2 for the rest.",
            positive=True,
        ),
    )
    u_bounds: tuple[float, float] = field(
        default=(-2.0, 2.0), metadata=doc("Forward speed bounds in [m/s].", interval=True)
    )
    w_bounds: tuple[float, float] = field(
        default=(-3.0, 3.0), metadata=doc("Turn rate bounds in [rad/s].", interval=True)
    )
    delay_compensation: bool = field(
        default=False,
        metadata=doc(
            "Predict the state forward over assumed_delay before each solve, with the inputs already sent (or "
            "the odometry, with an estimator); with plant.mismatch.computation_delay = 'measured', also over the "
            "last solve's time, from where the robot will be when its input applies (docs/estimation.md)."
        ),
    )
    assumed_delay: float | None = field(
        default=None,
        metadata=doc(
            "The measurement delay the controller believes in, in [s] (not read from the plant's mismatch); "
            "needed by delay_compensation, and ignored without it (so that a sweep can set it for every "
            "controller, e.g. linked to the measurement delay).",
            minimum=0.0,
        ),
    )

    @property
    def input_lower(self) -> tuple[float, float]:
        """Lower input bounds (u [m/s], w [rad/s]): ``(u_bounds[0], w_bounds[0])``."""
        return (self.u_bounds[0], self.w_bounds[0])

    @property
    def input_upper(self) -> tuple[float, float]:
        """Upper input bounds (u [m/s], w [rad/s]): ``(u_bounds[1], w_bounds[1])``."""
        return (self.u_bounds[1], self.w_bounds[1])

    @property
    def prediction_horizon(self) -> int:
        """Samples of the reference the controller looks ahead (none for a feedback law; an MPC's p)."""
        return 0

    @property
    def is_mpc(self) -> bool:
        """True for the shipped predictive controllers (sampled at dt, solving an optimisation)."""
        return self.type in MPC_TYPES

    @property
    def is_feedback_law(self) -> bool:
        """True for the shipped feedback laws (sampled at the plant step, stabilising a setpoint only)."""
        return self.type in FEEDBACK_TYPES

    @property
    def may_predict(self) -> bool:
        """True where solve records may come (the MPCs, and any controller nlmpc-mj does not ship)."""
        return not self.is_feedback_law


@dataclass(frozen=True)
class FeedbackLawOptions(ControllerOptions):
    """The paper's feedback laws: continuous-time laws sampled at dt, stabilising a setpoint."""

    saturate: bool = field(
        default=False,
        metadata=doc("Clip the law's input to the input bounds (the paper's laws run unbounded)."),
    )


@dataclass(frozen=True)
class SamsonConfig(FeedbackLawOptions):
    """Samson's time-varying feedback (9)-(10), f(y, t) = y sin t: V' = -k1 x^2 - k2 z^2."""

    type: ControllerType = field(default="samson", metadata=doc("samson (see controller.type)."))
    k1: float = field(default=1.0, metadata=doc("Gain on x, in [1/s].", positive=True))
    k2: float = field(default=1.0, metadata=doc("Gain on z, in [1/s].", positive=True))


@dataclass(frozen=True)
class AstolfiConfig(FeedbackLawOptions):
    """Astolfi's discontinuous feedback (11): u = -k x1 / cos th, w = p2 x2 / x1 + p3 th."""

    type: ControllerType = field(default="astolfi", metadata=doc("astolfi (see controller.type)."))
    k: float = field(default=1.0, metadata=doc("Gain k of u, in [1/s]; x1 decays at this rate.", positive=True))
    p2: float = field(default=25.0, metadata=doc("Gain p2 of w on x2 / x1, in [1/s]."))
    p3: float = field(default=-5.0, metadata=doc("Gain p3 of w on the heading, in [1/s]."))


@dataclass(frozen=True)
class MpcOptions(ControllerOptions):
    """Criterion (5) over a horizon, and its constraints: what the predictive controllers share."""

    prediction_horizon: int = field(default=10, metadata=doc("p, in samples.", minimum=1))
    control_horizon: int = field(kw_only=True, metadata=doc("m <= p, in samples. Default: p.", minimum=1))
    Q: Matrix = field(default=_eye(3, 1.0), metadata=doc("State error weight (3x3).", matrix=3, psd=True))
    P: Matrix = field(default=_eye(2, 0.0), metadata=doc("Input weight (2x2).", matrix=2, psd=True))
    R: Matrix = field(default=_eye(2, 0.1), metadata=doc("Input-change weight (2x2).", matrix=2, psd=True))
    weight_growth: float = field(
        default=1.0,
        metadata=doc("gamma: stage l is weighted gamma^(l-1) Q (2 = exponential).", positive=True),
    )
    terminal_weight: Matrix = field(
        default=_eye(3, 0.0), metadata=doc("Omega, terminal error weight (3x3).", matrix=3, psd=True)
    )
    terminal_constraint: bool = field(
        default=False, metadata=doc("Impose x(k+p|k) = r(k+p) as an equality constraint.")
    )
    du_max: tuple[float, float] | None = field(
        default=None,
        metadata=doc(
            "Input-rate bounds |du(k+l)| per sample, [m/s, rad/s]; none if absent. 'robot': what the robot's "
            "nominal torque, inertia and grip allow in one sample of dt (nlmpc_mj.robot.limits; "
            "docs/robot_limits.md), resolved to numbers at load time, the same on either plant.",
            positive=True,
            words=("robot",),
        ),
    )
    lateral_accel_max: float | None = field(
        default=None,
        metadata=doc(
            "Bound on |u w| in [m/s^2] (the centripetal acceleration) for every predicted input u(k+1) .. "
            "u(k+m); none if absent. 'robot': a share of the robot's lateral grip (nlmpc_mj.robot.limits), "
            "resolved to a number at load time. The linearised MPC imposes it linearised at u(k).",
            positive=True,
            words=("robot",),
            binds=True,
        ),
    )
    position_box: tuple[float, float, float, float] | None = field(
        default=None,
        metadata=doc("State constraint on the predicted position: [x_min, x_max, y_min, y_max] in [m]."),
    )

    @property
    def m(self) -> int:
        """The control horizon m (the paper's name for ``control_horizon``)."""
        return self.control_horizon


@dataclass(frozen=True)
class ControllerConfig(MpcOptions):
    """The paper's NLMPC: problem (6) solved every sample."""

    type: ControllerType = field(default="nlmpc", metadata=doc("nlmpc (see controller.type)."))
    solver: SolverName = field(
        default="sqp",
        metadata=doc(
            "sqp (sqpmethod with a Gauss-Newton Hessian; as the paper), ipopt (exact Hessian, the "
            "baseline), or rti (one Gauss-Newton SQP iteration per sample, real-time iteration)."
        ),
    )
    qp_solver: QpSolverName = field(
        default="daqp",
        metadata=doc("QP solver of sqp and rti: daqp (dual active set, dense) or qrqp (CasADi's active set)."),
    )
    qp_retry: bool = field(
        default=True,
        metadata=doc("sqp/rti with daqp: retry a failed solve with qrqp before falling back on the last plan."),
    )
    line_search_steps: int | None = field(
        default=None,
        metadata=doc(
            "sqp: backtracking steps of the line search before a step is taken anyway (sqpmethod "
            "max_iter_ls). Default: 10 with daqp, 3 with qrqp (and in the qrqp retry).",
            minimum=1,
        ),
    )
    stationarity_tol: float = field(
        default=1e-6,
        metadata=doc(
            "sqp: stop when the Lagrangian gradient's largest entry is below this (sqpmethod tol_du); "
            "ipopt keeps its own defaults.",
            positive=True,
        ),
    )
    jit: bool = field(
        default=True,
        metadata=doc(
            "sqp and rti: compile f, g, their Jacobian and the Gauss-Newton Hessian to C with the system "
            "compiler ($CC, $CFLAGS), cached between runs ($NLMPC_MJ_CACHE or ~/.cache/nlmpc-mj); they run "
            "interpreted if there is no compiler. ipopt, the baseline, always runs interpreted."
        ),
    )
    transcription: Transcription = field(
        default="single_shooting",
        metadata=doc("single_shooting (the paper's sequential) or multiple_shooting (simultaneous)."),
    )
    discretisation: Discretisation = field(
        default="exact", metadata=doc("exact unicycle step for held inputs, or RK4 with substeps.")
    )
    rk4_substeps: int = field(default=4, metadata=doc("RK4 substeps per sample.", minimum=1))
    model: PredictionModel = field(
        default="kinematic",
        metadata=doc(
            "The prediction model. kinematic: the unicycle with velocity inputs (the paper's). dynamic: "
            "the paper's dynamic input extension, states (x, y, theta, u, w) and inputs the accelerations "
            "(a [m/s^2], alpha [rad/s^2]) held over each sample; the plant still receives velocity commands, "
            "the predicted velocity at the end of the first sample; u_bounds and w_bounds bound the predicted "
            "velocities; P weighs them and R weighs dt times the accelerations (docs/controller.md).",
            binds=True,
        ),
    )
    accel_max: tuple[float, float] | None = field(
        default=None,
        metadata=doc(
            "model = dynamic: bounds on |a| [m/s^2] and |alpha| [rad/s^2]. 'robot' (the default with model = "
            "dynamic): the robot's per-sample rate bound of du_max = 'robot' spread over the sample, "
            "du_max(dt) / dt (docs/controller.md), resolved to numbers at load time. None (built by hand): no "
            "bound. A du_max also bounds dt times the accelerations.",
            positive=True,
            words=("robot",),
            binds=True,
        ),
    )
    max_iter: int = field(default=200, metadata=doc("Solver iteration limit per solve.", minimum=1))
    accept_suboptimal: bool = field(
        default=False,
        metadata=doc(
            "Use the plan of a solve that stopped at max_iter if its point is feasible (every bound and "
            "constraint within 1e-6) and finite, instead of counting the solve as failed and falling back on "
            "the last plan (before any success: zero velocity). Off by default (the committed results). From "
            "some starts the Gauss-Newton SQP ends max_iter still above stationarity_tol, near IPOPT's cost, at "
            "every sample; off, the robot then never moves (docs/attraction.md). An infeasible problem (an "
            "unreachable terminal constraint) still fails."
        ),
    )


@dataclass(frozen=True)
class LinearisedConfig(MpcOptions):
    """The successively linearised MPC: one QP per sample, linearised along the reference."""

    type: ControllerType = field(default="linearised", metadata=doc("linearised (see controller.type)."))
    qp_solver: QpSolverName = field(
        default="qrqp",
        metadata=doc("QP solver: qrqp (CasADi's active set, 2000 iterations) or daqp (dual active set, dense)."),
    )

    @property
    def model(self) -> PredictionModel:
        """The prediction model: the kinematic unicycle, the only one the linearised MPC has."""
        return "kinematic"


@dataclass(frozen=True)
class PluginConfig(MpcOptions):
    """A controller nlmpc-mj does not ship: a module:attr plug-in or an installed package's name. It gets
    criterion (5)'s keys (which it may use or ignore) and its own [controller.params], checked against what the
    plug-in declares (docs/plugins.md)."""

    type: ControllerType = field(default="module:attr", metadata=doc("The plug-in (see controller.type)."))
    params: Params = field(
        default_factory=Params,
        metadata=doc(
            "The plug-in's keyword arguments ([controller.params]), checked against its Params dataclass or its "
            "signature's annotations and defaults (docs/plugins.md).",
            table=True,
        ),
    )
    plugin_path: tuple[str, ...] = field(
        default=(),
        metadata=doc(
            "Folders put first on sys.path to import a 'module:attr' type, relative to the config file. "
            "The loader adds the config file's folder (and a sweep file's) after them, and stores them all "
            "absolute, so that a sweep's workers import the plug-in too.",
            strings=True,
        ),
    )


OPTION_CLASSES: tuple[type[ControllerOptions], ...] = (
    ControllerConfig,
    LinearisedConfig,
    SamsonConfig,
    AstolfiConfig,
    PluginConfig,
)
"""Every controller options class nlmpc-mj defines (a key of none of them is unknown for every type)."""
