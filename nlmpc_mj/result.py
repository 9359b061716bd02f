"""What a run produced: metrics and trajectories, for scripts and for the output writers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers.base import SolveRecord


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
    """

    t: list[float] = field(default_factory=list)
    pose: list[np.ndarray] = field(default_factory=list)
    measured: list[np.ndarray] = field(default_factory=list)
    command: list[np.ndarray] = field(default_factory=list)
    ref: list[np.ndarray] = field(default_factory=list)
    records: list[SolveRecord | None] = field(default_factory=list)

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
    """

    config: ExperimentConfig
    metrics: dict[str, object]
    control: ControlTrace
    times: np.ndarray
    poses: np.ndarray
    refs: np.ndarray
