"""What a run produced: metrics and trajectories, for scripts and for the output writers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NotRequired, TypedDict

import numpy as np

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers.base import SolveRecord
from nlmpc_mj.estimation.observer import Estimate
from nlmpc_mj.plants.base import PlantMetrics


class SolveTimes(TypedDict):
    """Solve wall times over the MPC solves in [ms]; None without a solve (feedback laws)."""

    median: float | None
    p95: float | None
    max: float | None


class RunMetrics(TypedDict):
    """The metrics :func:`nlmpc_mj.metrics.compute_metrics` computes from a run's trajectories: the entries of
    :data:`nlmpc_mj.metrics.METRICS` whose source is "run", documented there (with their units)."""

    integrated_error: float
    integrated_position_error: float
    final_state: list[float]
    final_position_error: float
    final_heading_error: float
    settling_time: float | None
    solve_time_ms: SolveTimes
    solver_failures: int
    steps: int
    max_abs_input: list[float]
    input_bound_violations: int
    simulated_time: float
    wall_time: float
    real_time_factor: float | None


class Warnings(TypedDict):
    """The run's solver and physics warnings, by kind, with their counts (none of them is printed one by one).

    Attributes:
        solver: Solves that failed (the run went on with the last plan) or needed the qrqp retry, by the
            solver's return status ("Infeasible_Problem_Detected", "qrqp retry: Solve_Succeeded", ...).
        physics: MuJoCo's warnings: those of mjData.warning by name ("mjWARN_BADQACC", ...), and its other
            messages by text ("Linesearch objective is not convex", ...); empty for the kinematic plant.
    """

    solver: dict[str, int]
    physics: dict[str, int]


class EstimationMetrics(TypedDict):
    """metrics.json's ``estimation``, for a run with an estimator or delay compensation (docs/estimation.md).

    Attributes:
        estimated_parameters: The final estimates by name (those in ``estimator.estimate``) [-].
        position_rms: RMS over the samples of the distance from the pose the controller was given to the true
            pose at the sample [m].
        heading_rms: The same for the heading [rad].
        measured_position_rms: RMS distance of the raw measurement from the true pose at the sample [m].
        measured_heading_rms: The same for the heading [rad].
        estimator_failures: Samples whose estimate failed (an MHE solve that did not converge) and were
            dead-reckoned from the last estimate instead.
    """

    estimated_parameters: dict[str, float]
    position_rms: float
    heading_rms: float
    measured_position_rms: float
    measured_heading_rms: float
    estimator_failures: int


class RequirementResult(TypedDict):
    """One requirement's entry in metrics.json's ``requirements`` (:mod:`nlmpc_mj.requirements`).

    Attributes:
        robustness: The formula's robustness degree at t = 0, in the unit of its predicates' signals; None where it
            is not a number (NaN: e.g. the square root of a negative signal), which is not satisfied.
        satisfied: robustness >= 0.
    """

    robustness: float | None
    satisfied: bool


class Metrics(RunMetrics, PlantMetrics):
    """metrics.json: the run's metrics (:class:`RunMetrics`), the plant's own (:class:`PlantMetrics`, those the
    plant measures) and the closed loop's: the entries of :data:`nlmpc_mj.metrics.METRICS` whose source is "loop",
    documented there (``warnings`` is :class:`Warnings`, ``estimation`` :class:`EstimationMetrics`)."""

    computation_overruns: int
    inputs_clipped: int
    time_split: dict[str, float]
    status: str
    failure_reason: str | None
    warnings: Warnings
    config: dict[str, Any]
    estimation: NotRequired[EstimationMetrics]
    requirements: NotRequired[dict[str, RequirementResult]]


@dataclass
class ControlTrace:
    """One row per control sample.

    Attributes:
        t: Sample times in [s], shape (K,).
        pose: True pose at each sample, (K, 3).
        measured: Pose the controller saw, (K, 3).
        command: Input held from each sample, (K, 2).
        ref: Reference pose at each sample, (K, 3).
        records: The MPC solve record of each sample (None for feedback laws).
        estimates: What the observer made of each sample's measurement (empty without an estimator or delay
            compensation; then ``measured`` is what the controller saw).
    """

    t: list[float] = field(default_factory=list)
    pose: list[np.ndarray] = field(default_factory=list)
    measured: list[np.ndarray] = field(default_factory=list)
    command: list[np.ndarray] = field(default_factory=list)
    ref: list[np.ndarray] = field(default_factory=list)
    records: list[SolveRecord | None] = field(default_factory=list)
    estimates: list[Estimate] = field(default_factory=list)

    def status(self) -> list[str]:
        """ "ok", "failed:<solver status>" or "feedback" per sample."""
        out = []
        for rec in self.records:
            if rec is None:
                out.append("feedback")
            else:
                out.append("ok" if rec.success else f"failed:{rec.status}")
        return out

    def solve_ms(self) -> np.ndarray:
        """Solve wall time per sample in [ms] (NaN for feedback laws)."""
        return np.array([np.nan if r is None else 1e3 * r.solve_time for r in self.records])


@dataclass
class Result:
    """A finished (or ended early) run.

    Attributes:
        config: The resolved config.
        metrics: The metrics written to metrics.json.
        control: Per-sample trace.
        times: Plant-rate times in [s], (N + 1,).
        poses: Plant-rate true poses, (N + 1, 3).
        refs: Plant-rate reference poses, (N + 1, 3).
        traceback: The traceback of the unexpected exception that ended the run (status "error"), else None;
            written to ``error.txt`` beside metrics.json.
    """

    config: ExperimentConfig
    metrics: Metrics
    control: ControlTrace
    times: np.ndarray
    poses: np.ndarray
    refs: np.ndarray
    traceback: str | None = None
