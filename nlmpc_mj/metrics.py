"""Metrics of a run: the paper's integrated error, settling, input use and solver statistics; and
:data:`METRICS`, the one list of metrics.json's entries (their meaning, unit and results.csv columns)."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers.base import ITERATION_LIMIT, outside_bounds
from nlmpc_mj.plants.base import PlantMetrics
from nlmpc_mj.result import ControlTrace, EstimationMetrics, RunMetrics, Warnings

SETTLE_POSITION = 0.01
"""Position error in [m] below which a run counts as settled."""
SETTLE_HEADING = 0.02
"""Heading error in [rad] below which a run counts as settled."""


def integrated_error(times: np.ndarray, poses: np.ndarray, refs: np.ndarray) -> float:
    """(1/T) * integral of |x - r|^2 dt (trapezoid), the paper's measure of convergence."""
    if len(times) < 2:
        return float("nan")
    sq = np.sum((poses - refs) ** 2, axis=1)
    return float(np.trapezoid(sq, times) / (times[-1] - times[0]))


def integrated_position_error(times: np.ndarray, poses: np.ndarray, refs: np.ndarray) -> float:
    """(1/T) * integral of |p - p_r|^2 dt over the position only, in [m^2].

    The paper's measure also counts the continuous heading: an extra turn adds (2 pi)^2 for as long as it
    lasts, although the robot may be on its path. This one does not.
    """
    return integrated_error(times, poses[:, :2], refs[:, :2])


def settling_time(times: np.ndarray, poses: np.ndarray, refs: np.ndarray) -> float | None:
    """The first time after which position error <= 0.01 m and heading error <= 0.02 rad hold to the end."""
    pos = np.hypot(*(poses[:, :2] - refs[:, :2]).T)
    head = np.abs(poses[:, 2] - refs[:, 2])
    bad = np.flatnonzero((pos > SETTLE_POSITION) | (head > SETTLE_HEADING))
    if len(bad) == 0:
        return float(times[0])
    if bad[-1] == len(times) - 1:
        return None
    return float(times[bad[-1] + 1])


def tracking_time(times: np.ndarray, poses: np.ndarray, refs: np.ndarray, tolerance: float) -> float | None:
    """The first time after which the position error stays <= ``tolerance`` [m] to the end."""
    pos = np.hypot(*(poses[:, :2] - refs[:, :2]).T)
    bad = np.flatnonzero(pos > tolerance)
    if len(bad) == 0:
        return float(times[0])
    if bad[-1] == len(times) - 1:
        return None
    return float(times[bad[-1] + 1])


def compute_metrics(
    cfg: ExperimentConfig,
    control: ControlTrace,
    times: np.ndarray,
    poses: np.ndarray,
    refs: np.ndarray,
    wall_time: float,
) -> RunMetrics:
    """All metrics of metrics.json except the config and the plant's own."""
    ctrl = cfg.controller
    commands = np.array(control.command).reshape(-1, 2)
    outside = outside_bounds(commands, np.array(ctrl.input_lower), np.array(ctrl.input_upper))
    violations = int(np.sum(np.any(outside, axis=1)))
    solve_ms = control.solve_ms()
    solved = solve_ms[np.isfinite(solve_ms)]
    failures = sum(1 for r in control.records if r is not None and not r.success)
    final, final_ref = poses[-1], refs[-1]
    simulated = float(times[-1] - times[0])
    return {
        "integrated_error": integrated_error(times, poses, refs),
        "integrated_position_error": integrated_position_error(times, poses, refs),
        "final_state": final.tolist(),
        "final_position_error": float(np.hypot(*(final[:2] - final_ref[:2]))),
        "final_heading_error": float(abs(final[2] - final_ref[2])),
        "settling_time": settling_time(times, poses, refs),
        "solve_time_ms": {
            "median": float(np.median(solved)) if len(solved) else None,
            "p95": float(np.percentile(solved, 95)) if len(solved) else None,
            "max": float(np.max(solved)) if len(solved) else None,
        },
        "solver_failures": failures,
        "steps": len(control.t),
        "max_abs_input": np.max(np.abs(commands), axis=0).tolist() if len(commands) else [0.0, 0.0],
        "input_bound_violations": violations,
        "simulated_time": simulated,
        "wall_time": wall_time,
        "real_time_factor": simulated / wall_time if wall_time > 0 else None,
    }


RETRY = "qrqp retry"
"""The prefix of the status of a solve that daqp failed and the qrqp retry finished."""


ACCEPTED = "accepted: "
"""The prefix of the status of a solve stopped at max_iter that the NLMPC used (``accept_suboptimal``)."""


def solver_warnings(control: ControlTrace) -> dict[str, int]:
    """Solves that failed, needed the qrqp retry, or stopped at max_iter and were used (``accept_suboptimal``:
    counted as "accepted: <status>"), by the solver's return status."""
    counts: Counter[str] = Counter()
    for r in control.records:
        if r is None:
            continue
        if r.success and ITERATION_LIMIT in r.status:
            counts[ACCEPTED + r.status] += 1
        elif not r.success or r.status.startswith(RETRY):
            counts[r.status] += 1
    return dict(counts.most_common())


def estimation_metrics(control: ControlTrace, failures: int = 0) -> EstimationMetrics:
    """metrics.json's ``estimation``: the final parameter estimates, how far the pose the controller was
    given, and the raw measurement, were from the true pose at each sample (RMS), and the estimator's failed
    samples (``failures``)."""
    n = min(len(control.estimates), len(control.pose))  # a run can end between the two in a sample
    true = np.reshape(control.pose[:n], (-1, 3))
    given = np.reshape([e.state for e in control.estimates[:n]], (-1, 3))
    measured = np.reshape(control.measured[:n], (-1, 3))

    def rms(values: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(values)))) if len(values) else float("nan")

    return {
        "estimated_parameters": dict(control.estimates[-1].parameters) if n else {},
        "position_rms": rms(np.hypot(*(given[:, :2] - true[:, :2]).T)),
        "heading_rms": rms(given[:, 2] - true[:, 2]),
        "measured_position_rms": rms(np.hypot(*(measured[:, :2] - true[:, :2]).T)),
        "measured_heading_rms": rms(measured[:, 2] - true[:, 2]),
        "estimator_failures": failures,
    }


def run_warnings(control: ControlTrace, plant: PlantMetrics) -> Warnings:
    """metrics.json's ``warnings``: the solver's (:func:`solver_warnings`) and the plant's, counted."""
    physics = Counter({**plant.get("physics_warnings", {}), **plant.get("physics_messages", {})})
    return {"solver": solver_warnings(control), "physics": dict(physics.most_common())}


def warnings_line(warnings: Warnings, shown: int = 5) -> str | None:
    """The one stderr line of a run's warnings, e.g. ``warning: 2 solver warnings (Infeasible_Problem_Detected:
    2), 50 MuJoCo warnings (Linesearch objective is not convex: 50); counts in metrics.json``; None without any.
    """
    parts = []
    for counts, label in ((warnings["solver"], "solver"), (warnings["physics"], "MuJoCo")):
        total = sum(counts.values())
        if not total:
            continue
        ranked = sorted(counts.items(), key=lambda kv: -kv[1])
        listed = ", ".join(f"{k}: {n}" for k, n in ranked[:shown])
        more = f", and {len(ranked) - shown} more kinds" if len(ranked) > shown else ""
        parts.append(f"{total} {label} warning{'s' if total != 1 else ''} ({listed}{more})")
    if not parts:
        return None
    return f"warning: {', '.join(parts)}; counts in metrics.json (warnings)"


def _one(value: Any) -> tuple[Any, ...]:
    return (value,)


def _flag(value: Any) -> tuple[Any, ...]:
    return (bool(value),)  # a plant that does not report it did not tip


def _pair(value: Any) -> tuple[Any, ...]:
    return tuple(value) if value is not None else (None, None)


def _parts(*keys: str) -> Callable[[Any], tuple[Any, ...]]:
    def cells(value: Any) -> tuple[Any, ...]:
        return tuple((value or {}).get(k) for k in keys)

    return cells


def _warning_cells(value: Any) -> tuple[Any, ...]:
    """``warnings``' results.csv cells: the solver's and the physics' totals, then each by kind (JSON)."""
    solver, physics = ((value or {}).get(kind) or {} for kind in ("solver", "physics"))
    return sum(solver.values()), sum(physics.values()), _json(solver), _json(physics)


def _json(counts: Mapping[str, int]) -> str:
    return json.dumps(dict(counts), sort_keys=True)


@dataclass(frozen=True)
class Metric:
    """One entry of metrics.json, and the results.csv columns a sweep flattens it to.

    Attributes:
        name: Its key in metrics.json.
        doc: What it is, with its unit in [brackets] (docs/outputs.md's table).
        source: Who reports it: "run" (:func:`compute_metrics`, :class:`~nlmpc_mj.result.RunMetrics`), "plant"
            (a plant that measures it, :class:`~nlmpc_mj.plants.base.PlantMetrics`), "loop" (the closed loop,
            :class:`~nlmpc_mj.result.Metrics`).
        columns: Its results.csv columns, in order; () if a sweep does not keep it.
        cells: Its metrics.json value (None where the run has none) to the columns' cells.
    """

    name: str
    doc: str
    source: Literal["run", "plant", "loop"]
    columns: tuple[str, ...] = ()
    cells: Callable[[Any], tuple[Any, ...]] = _one


METRICS: tuple[Metric, ...] = (
    Metric(
        "integrated_error",
        "(1/T) times the integral of \\|x - r\\|^2 over [x, y, theta] (trapezoid), the paper's measure; the heading is "
        "continuous, so an extra turn counts",
        "run",
        ("integrated_error",),
    ),
    Metric("integrated_position_error", "the same over [x, y] only [m^2]", "run", ("integrated_position_error",)),
    Metric("final_state", "[x, y, theta] at the end [m, m, rad]", "run"),
    Metric("final_position_error", "distance from the reference at the end [m]", "run", ("final_position_error",)),
    Metric("final_heading_error", "\\|theta - theta_r\\| at the end [rad]", "run", ("final_heading_error",)),
    Metric(
        "settling_time",
        "from when position error <= 0.01 m and heading error <= 0.02 rad hold to the end [s], or null",
        "run",
        ("settling_time",),
    ),
    Metric("solve_time_ms", "{median, p95, max} of the solves' wall time [ms] (null for feedback laws)", "run"),
    Metric(
        "solver_failures",
        "solves that failed; the run went on with the last successful plan, then zero velocity",
        "run",
        ("solver_failures",),
    ),
    Metric("steps", "control samples taken", "run", ("steps",)),
    Metric(
        "max_abs_input", "largest \\|u\\| [m/s], \\|w\\| [rad/s] commanded", "run", ("max_abs_u", "max_abs_w"), _pair
    ),
    Metric(
        "input_bound_violations",
        "samples whose command lies outside the input bounds (beyond round-off)",
        "run",
        ("input_bound_violations",),
    ),
    Metric(
        "wheel_slip",
        "MuJoCo: {max, mean} contact-point slip speed of the wheels [m/s]",
        "plant",
        ("wheel_slip_max", "wheel_slip_mean"),
        _parts("max", "mean"),
    ),
    Metric("max_roll", "MuJoCo: largest \\|roll\\| of the chassis [rad]", "plant", ("max_roll",)),
    Metric("max_pitch", "MuJoCo: largest \\|pitch\\| of the chassis [rad]", "plant", ("max_pitch",)),
    Metric("tipped", "MuJoCo: the run ended because the robot tipped over", "plant", ("tipped",), _flag),
    Metric(
        "command_tracking_rms",
        "MuJoCo: RMS of achieved minus commanded [u, w] over the physics steps [m/s, rad/s]",
        "plant",
        ("tracking_rms_u", "tracking_rms_w"),
        _pair,
    ),
    Metric(
        "computation_overruns",
        "samples whose computation delay exceeded `dt` (see `plant.mismatch.computation_delay`)",
        "loop",
        ("computation_overruns",),
    ),
    Metric("simulated_time", "simulated time [s]", "run"),
    Metric("real_time_factor", "simulated over wall time of the closed loop", "run", ("real_time_factor",)),
    Metric("wall_time", "wall time of the closed loop [s]", "run", ("wall_time",)),
    Metric(
        "time_split",
        "the closed loop's wall time [s]: `physics` (the plant's apply and advance, with its statistics), `solver`, "
        "`other` (measuring, logging, bookkeeping), and on MuJoCo `physics_step`, the part of physics inside "
        "MuJoCo's stepping",
        "loop",
        ("physics_time", "solver_time", "other_time"),
        _parts("physics", "solver", "other"),
    ),
    Metric(
        "warnings",
        "`{solver: {status: count}, physics: {kind: count}}`: failed or retried solves by their status, and "
        "MuJoCo's warnings by kind (its `mjData.warning` counters and its printed messages); one stderr line sums "
        "them ([errors.md](errors.md)). results.csv: the totals, and the same counts as JSON",
        "loop",
        ("solver_warning_total", "physics_warning_total", "solver_warning_counts", "physics_warning_counts"),
        _warning_cells,
    ),
    Metric(
        "inputs_clipped",
        "samples whose input a plug-in controller returned outside the bounds, clipped to them (a shipped "
        "controller's input is applied as returned: `input_bound_violations`)",
        "loop",
        ("inputs_clipped",),
    ),
    Metric(
        "status",
        "`completed`, `failed` (the plant failed), `interrupted` (SIGINT or SIGTERM) or `error` (a controller's "
        "output failed its check, or an unexpected exception: [Errors](#errors))",
        "loop",
    ),
    Metric("failure_reason", "why the run ended early (one line), else null", "loop"),
    Metric(
        "physics_warnings",
        "MuJoCo: its `mjData.warning` counters by name, with their counts (a part of `warnings.physics`)",
        "plant",
    ),
    Metric(
        "physics_messages",
        "MuJoCo: its printed warnings by message, with their counts (the other part of `warnings.physics`)",
        "plant",
    ),
    Metric(
        "robot",
        "MuJoCo: the simulated robot's nominal parameters, read from its MJCF: `name`, `wheel_radius`, "
        "`track_width`, masses, inertias, offsets, `torque_limit`, `speed_limit`, `kv`, `friction`, `gravity` (SI "
        "units; [mujoco_plant.md](mujoco_plant.md))",
        "plant",
    ),
    Metric(
        "estimation",
        "with an estimator or delay compensation: the final parameter estimates and how far the pose the "
        "controller was given was from the truth (the paragraph after this table)",
        "loop",
    ),
    Metric(
        "requirements",
        "with `[requirements]`: per name, `robustness` (the formula's robustness degree at t = 0, in the unit of "
        "its predicates' signals) and `satisfied` (robustness >= 0) ([requirements.md](requirements.md)); "
        "results.csv: `robustness.<name>` per requirement",
        "loop",
    ),
    Metric("config", "the fully resolved config, every default filled in: loading it again gives the same run", "loop"),
)
"""metrics.json's entries (``provenance`` aside, which the writer adds), in the order of their results.csv
columns: the one list that :class:`~nlmpc_mj.result.RunMetrics`, ``Metrics``, the sweep's columns
(:data:`CSV_COLUMNS`, :func:`csv_cells`) and docs/outputs.md's table (:func:`metrics_table`) follow."""

CSV_COLUMNS: tuple[str, ...] = tuple(c for m in METRICS for c in m.columns)
"""results.csv's metric columns, in order (a sweep puts its outcome columns, status and passed, first)."""


def column(name: str) -> str:
    """``name`` if it is a results.csv metric column (so that a reader's names are checked where it is imported)."""
    if name not in CSV_COLUMNS:
        raise KeyError(f"{name!r} is not a results.csv metric column; they are {', '.join(CSV_COLUMNS)}")
    return name


def csv_cells(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """A run's metrics as results.csv's metric columns (None where the run has no value, e.g. a kinematic plant's
    wheel slip)."""
    out: dict[str, Any] = {}
    for m in METRICS:
        if m.columns:
            out.update(zip(m.columns, m.cells(metrics.get(m.name)), strict=True))
    return out


def metrics_table() -> str:
    """docs/outputs.md's table of metrics.json's entries: key, meaning, results.csv columns."""
    lines = ["| key | meaning | results.csv |", "|---|---|---|"]
    for m in METRICS:
        columns = ", ".join(f"`{c}`" for c in m.columns)
        lines.append(f"| `{m.name}` | {m.doc} | {columns} |")
    return "\n".join(lines) + "\n"
