"""Metrics of a run: the paper's integrated error, settling, input use and solver statistics."""

from __future__ import annotations

from collections import Counter

import numpy as np

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers.base import outside_bounds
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


def solver_warnings(control: ControlTrace) -> dict[str, int]:
    """Solves that failed or needed the qrqp retry, by the solver's return status."""
    counts = Counter(
        r.status for r in control.records if r is not None and (not r.success or r.status.startswith(RETRY))
    )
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
