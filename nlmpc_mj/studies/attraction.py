"""Region of attraction: where each stabilising controller converges from, on a map of initial poses.

A map is one controller on one plant from every start of a grid of poses around the goal (the origin): each
start is a run of the controller's paper experiment from that pose (``with_values``; the starts run on the
sweep runner's pool, :func:`nlmpc_mj.robustness.runner.run_tasks`), classified by :func:`classify`. For the
NLMPC's stalled starts, :func:`first_sample` shows the solver's view of the first sample.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.config.variants import with_values

CONTROLLERS: dict[str, str] = {
    "fig03_samson": "paper/fig03_samson",
    "fig04_astolfi": "paper/fig04_astolfi",
    "fig05_constant": "paper/fig05_constant",
    "fig07_exponential": "paper/fig07_exponential",
    "fig08_terminal_constraint": "paper/fig08_terminal_constraint",
    "fig09_exponential_terminal_constraint": "paper/fig09_exponential_terminal_constraint",
}
"""The stabilising controllers of the paper (and fig. 5, which the paper shows does not stabilise), by map
name: their shipped experiment."""
PLANTS = ("kinematic", "mujoco")
CLASSES = ("converged", "stalled", "other", "failed")
"""How a start ends: converged (within :class:`Thresholds`), stalled (never moved), other (moved, did not
converge), failed (the run did not complete: tipped, a physics blow-up, the controller raised)."""


@dataclass(frozen=True)
class Thresholds:
    """What counts as converged and as never moving.

    Attributes:
        position: Final position error at most this [m] (the sweeps' pass rule).
        heading: Final |heading error| at most this [rad].
        moved: A path shorter than this [m] never moved.
    """

    position: float = 0.05
    heading: float = 0.1
    moved: float = 0.01


@dataclass(frozen=True)
class Start:
    """An initial pose [m, m, rad]."""

    x: float
    y: float
    theta: float

    @property
    def distance(self) -> float:
        """Distance from the goal (the origin) [m]."""
        return math.hypot(self.x, self.y)


def grid_starts(half_width: float = 3.0, per_side: int = 5, headings: int = 8) -> list[Start]:
    """A square grid of positions within ``half_width`` [m] of the goal on each axis (``per_side`` per axis,
    the goal itself left out), times ``headings`` headings evenly spaced from -pi (so that the axes and the
    headings along and across them, where symmetry may hold the solver, are on the map)."""
    axis = np.linspace(-half_width, half_width, per_side)
    angles = -math.pi + 2 * math.pi * np.arange(headings) / headings
    return [Start(float(x), float(y), float(th)) for x in axis for y in axis if math.hypot(x, y) > 0 for th in angles]


def ring_starts(radii: Sequence[float] = (1.0, 2.0), bearings: int = 8, headings: int = 8) -> list[Start]:
    """Starts on circles of ``radii`` [m] around the goal: ``bearings`` positions on each (from the +x axis, so
    that the axes' lateral and head-on offsets are among them), times ``headings`` headings from -pi."""
    angles = -math.pi + 2 * math.pi * np.arange(headings) / headings
    return [
        Start(round(r * math.cos(b), 12), round(r * math.sin(b), 12), float(th))  # 0, not 1e-16, on the axes
        for r in radii
        for b in 2 * math.pi * np.arange(bearings) / bearings
        for th in angles
    ]


def start_config(
    base: ExperimentConfig, start: Start, plant: str, duration: float, accept_suboptimal: bool = False
) -> ExperimentConfig:
    """``base`` from ``start`` on ``plant`` for ``duration`` [s]; ``accept_suboptimal`` for an NLMPC only."""
    values: dict[str, Any] = {
        "initial_state": [start.x, start.y, start.theta],
        "plant.type": plant,
        "duration": duration,
    }
    if accept_suboptimal:
        values["controller.accept_suboptimal"] = True
    return with_values(base, values, source=f"attraction start {start}")


def path_length(poses: np.ndarray) -> float:
    """Length of the path through the positions of ``poses`` (K, >= 2) [m]."""
    xy = np.asarray(poses, dtype=float)[:, :2]
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


def classify(
    status: str, position_error: float, heading_error: float, path: float, thresholds: Thresholds = Thresholds()
) -> str:
    """One of :data:`CLASSES` for a run that ended with ``status``, the final errors [m, rad] and ``path`` [m].

    The heading error is compared wrapped to [-pi, pi] (metrics.json's is the plain difference)."""
    if status != "completed":
        return "failed"
    if path < thresholds.moved:
        return "stalled"
    if position_error <= thresholds.position and abs(math.remainder(heading_error, 2 * math.pi)) <= thresholds.heading:
        return "converged"
    return "other"


def run_start(config: ExperimentConfig, thresholds: Thresholds = Thresholds()) -> dict[str, Any]:
    """Run one start and return its row (never raises for the run's sake: an error is a failed row).

    The row: the start, ``class``, ``status``, the final errors [m, rad], ``path`` [m], ``solver_failures``
    (samples), ``suboptimal`` (samples whose plan was a feasible solve stopped at max_iter), and the first
    sample's solve: ``first_status``, ``first_iterations``, ``first_u`` and ``first_w`` (the input applied).
    """
    from nlmpc_mj.controllers.base import ITERATION_LIMIT
    from nlmpc_mj.loop import run_experiment

    x, y, th = config.initial_state
    row: dict[str, Any] = {"x": x, "y": y, "theta": th, "distance": math.hypot(x, y)}
    try:
        result = run_experiment(config)
    except Exception as exc:  # a broken run is a result of the map
        return {**row, "class": "failed", "status": "error", "error": f"{type(exc).__name__}: {exc}"}
    m = result.metrics
    path = path_length(np.array(result.control.pose))
    records = [r for r in result.control.records if r is not None]
    first = records[0] if records else None
    command = np.array(result.control.command[0]) if result.control.command else np.full(2, np.nan)
    row.update(
        {
            "class": classify(m["status"], m["final_position_error"], m["final_heading_error"], path, thresholds),
            "status": m["status"],
            "final_position_error": m["final_position_error"],
            "final_heading_error": m["final_heading_error"],
            "path": path,
            "solver_failures": m["solver_failures"],
            "suboptimal": sum(1 for r in records if r.success and r.status == ITERATION_LIMIT),
            "first_status": first.status if first else "",
            "first_iterations": first.iterations if first else 0,
            "first_u": float(command[0]),
            "first_w": float(command[1]),
            "error": m["failure_reason"] or "",
        }
    )
    return row


def run_map(configs: Sequence[ExperimentConfig], pool: Any) -> Iterator[tuple[int, dict[str, Any]]]:
    """Run ``configs`` on ``pool`` (:func:`nlmpc_mj.robustness.runner.executor`); yield (index, row) as each
    finishes. A start whose worker died is a failed row with how it died."""
    from nlmpc_mj.robustness.runner import Crash, Failure, run_tasks

    tasks = [(i, run_start, (cfg,)) for i, cfg in enumerate(configs)]
    for i, outcome in run_tasks(pool, tasks):
        if isinstance(outcome, Crash | Failure):
            x, y, th = configs[i].initial_state
            outcome = {"x": x, "y": y, "theta": th, "class": "failed", "status": "crashed", "error": outcome.reason}
        yield i, outcome


@dataclass(frozen=True)
class Count:
    """How many starts of a map ended in a class, with its Wilson 95% interval of the share."""

    n: int
    of: int
    low: float
    high: float


def counts(rows: Iterable[Mapping[str, Any]]) -> dict[str, Count]:
    """Per class of :data:`CLASSES`, the starts in it among ``rows``."""
    from nlmpc_mj.robustness.stats import wilson_interval

    classes = [r["class"] for r in rows]
    out = {}
    for c in CLASSES:
        n = classes.count(c)
        low, high = wilson_interval(n, len(classes))
        out[c] = Count(n, len(classes), low, high)
    return out


@dataclass(frozen=True)
class FirstSample:
    """The solver's view of the first sample from a start (the NLMPC's default solver, then IPOPT from the same
    warm start, for comparison).

    Attributes:
        guess_cost: Criterion (5) at the warm start (the initial input held over the horizon).
        guess_gradient: Largest |dJ/dU| at the warm start.
        status: The default solver's status (``qrqp retry: ...`` when daqp failed and qrqp was tried).
        iterations: Its iterations (both solves with the retry).
        cost: Criterion (5) at the point it returned.
        projected_gradient: Largest entry of the gradient projected on the input bounds at that point (0 at a
            stationary point of a bounds-only problem).
        violation: Largest bound or constraint violation of that point.
        u_returned: The first input of that point [m/s, rad/s].
        u_applied: The input the controller applied [m/s, rad/s] (the fallback when the solve failed).
        cost_history: Criterion (5) after (iterations, cost) for the iteration limits in ``HISTORY``, daqp alone.
        history_gradient: The projected gradient's largest entry after the last of them.
        ipopt_status, ipopt_iterations, ipopt_cost: IPOPT's solve from the same warm start.
    """

    guess_cost: float
    guess_gradient: float
    status: str
    iterations: int
    cost: float
    projected_gradient: float
    violation: float
    u_returned: tuple[float, float]
    u_applied: tuple[float, float]
    cost_history: tuple[tuple[int, float], ...]
    history_gradient: float
    ipopt_status: str
    ipopt_iterations: int
    ipopt_cost: float


HISTORY = (1, 2, 5, 10, 20, 50, 100, 200)
"""Iteration limits at which :func:`first_sample` reads the objective (the same solve stopped earlier)."""


def first_sample(config: ExperimentConfig) -> FirstSample:
    """The NLMPC's first solve from ``config``'s initial state, taken apart (:class:`FirstSample`)."""
    import casadi as ca

    from nlmpc_mj.controllers.nlmpc import Nlmpc
    from nlmpc_mj.controllers.nlp import gauss_newton_hessian, parameter_vector
    from nlmpc_mj.controllers.solvers import nlp_solver
    from nlmpc_mj.loop import build_controller

    reference, controller = build_controller(config)
    if not isinstance(controller, Nlmpc):
        raise TypeError(f"first_sample takes an NLMPC's config, not controller.type = {config.controller.type!r}")
    cfg = controller.cfg
    pb = controller.problem
    state = np.array(config.initial_state, dtype=float)
    refs = reference.state(controller._steps)
    params = parameter_vector(state, controller.u_prev, refs)
    plan = controller.plan.shifted()
    w0 = pb.guess(state, plan.T).full().ravel()
    gradient = ca.Function("grad", [pb.nlp["x"], pb.nlp["p"]], [ca.gradient(pb.nlp["f"], pb.nlp["x"])])
    u_applied, record = controller.compute(0.0, state)

    def solve(solver: Any) -> tuple[dict, np.ndarray]:
        sol = solver(x0=w0, p=params, lbx=pb.lbx, ubx=pb.ubx, lbg=pb.lbg, ubg=pb.ubg)
        return dict(solver.stats()), sol["x"].full().ravel()

    def projected(w: np.ndarray) -> float:
        # The gradient with the entries that point out of an active bound dropped: 0 at a stationary point.
        g = gradient(w, params).full().ravel()
        lower, upper = w <= pb.lbx + 1e-9, w >= pb.ubx - 1e-9
        return float(np.max(np.abs(np.where(lower, np.minimum(g, 0.0), np.where(upper, np.maximum(g, 0.0), g)))))

    w = _returned(pb, record)
    hess = gauss_newton_hessian(pb)
    history = []
    wk = w0
    for limit in HISTORY:
        stats, wk = solve(nlp_solver(pb.nlp, "sqp", limit, hess, False, cfg.qp_solver, cfg.stationarity_tol))
        history.append((int(stats.get("iter_count", limit)), float(pb.cost(wk, params))))
    stats, wi = solve(nlp_solver(pb.nlp, "ipopt", cfg.max_iter))
    violation = max(float(np.max(pb.lbx - w)), float(np.max(w - pb.ubx)), 0.0)
    if pb.nlp["g"].numel():
        gv = ca.Function("g", [pb.nlp["x"], pb.nlp["p"]], [pb.nlp["g"]])(w, params).full().ravel()
        violation = max(violation, float(np.max(pb.lbg - gv)), float(np.max(gv - pb.ubg)))
    return FirstSample(
        guess_cost=float(pb.cost(w0, params)),
        guess_gradient=float(np.max(np.abs(gradient(w0, params).full()))),
        status=record.status,
        iterations=record.iterations,
        cost=float(pb.cost(w, params)),
        projected_gradient=projected(w),
        violation=violation,
        u_returned=(float(record.predicted_inputs[0, 0]), float(record.predicted_inputs[0, 1])),
        u_applied=(float(u_applied[0]), float(u_applied[1])),
        cost_history=tuple(history),
        history_gradient=projected(wk),
        ipopt_status=str(stats.get("return_status")),
        ipopt_iterations=int(stats.get("iter_count", 0)),
        ipopt_cost=float(pb.cost(wi, params)),
    )


def ipopt_first_status(config: ExperimentConfig) -> str:
    """IPOPT's return status on the NLMPC's first problem from ``config``'s start and warm start (whether that
    problem is feasible at all: ``Infeasible_Problem_Detected`` when, e.g., a terminal constraint is out of
    the horizon's reach)."""
    from nlmpc_mj.controllers.nlmpc import Nlmpc
    from nlmpc_mj.controllers.nlp import parameter_vector
    from nlmpc_mj.controllers.solvers import nlp_solver
    from nlmpc_mj.loop import build_controller

    reference, controller = build_controller(config)
    if not isinstance(controller, Nlmpc):
        raise TypeError(f"ipopt_first_status takes an NLMPC's config, not controller.type = {config.controller.type!r}")
    pb = controller.problem
    state = np.array(config.initial_state, dtype=float)
    params = parameter_vector(state, controller.u_prev, reference.state(controller._steps))
    w0 = pb.guess(state, controller.plan.shifted().T).full().ravel()
    solver = nlp_solver(pb.nlp, "ipopt", controller.cfg.max_iter)
    solver(x0=w0, p=params, lbx=pb.lbx, ubx=pb.ubx, lbg=pb.lbg, ubg=pb.ubg)
    return str(solver.stats().get("return_status"))


def _returned(pb: Any, record: Any) -> np.ndarray:
    """The decision vector of a single-shooting solve's record (the paper's transcription, kinematic model): its
    inputs u(k+1) .. u(k+m), stage by stage."""
    return np.asarray(record.predicted_inputs[: pb.control_horizon], dtype=float).ravel()
