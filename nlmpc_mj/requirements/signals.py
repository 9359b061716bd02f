"""The signals a requirement may name: what each is, its unit, and its samples on the run's control grid.

Every signal is sampled on the monitor's grid t_k = k * p, k = 0 .. K, where K * p is the run's duration (so
the grid includes the end of the run) and p is the monitor period (:func:`monitor_period`): the control sample
time ``controller.dt``, or a whole number of control samples of at least :data:`MIN_PERIOD` where the controller
samples faster (a feedback law at the plant's 1 ms step), since monitoring costs in proportion to the samples. A run that ended early (tipped, a physics or
controller failure) holds its last sample to the end: the robot stays where it stopped. The plant's own
signals (the achieved velocities, tilt and wheel slip: :data:`PLANT_SIGNALS`) exist on the MuJoCo plant
only; the plant reports them at its own rate and they are reduced to the grid as each signal's doc says.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MIN_PERIOD",
    "PLANT_SIGNALS",
    "SIGNALS",
    "Signal",
    "available",
    "control_grid",
    "monitor_period",
    "run_signals",
]

MIN_PERIOD = 0.02
"""The shortest monitor period in [s]: RTAMT evaluates a formula in about 50 us per sample, so a 10 s run of a
feedback law sampled at 1 ms would cost 0.5 s per formula; at 20 ms its 501 samples cost a few percent of the run
(benchmarks/requirements.py)."""


@dataclass(frozen=True)
class Signal:
    """One signal of a run.

    Attributes:
        name: The name a formula uses.
        unit: Its unit.
        doc: What it is, and how it is sampled.
    """

    name: str
    unit: str
    doc: str


SIGNALS: tuple[Signal, ...] = (
    Signal("t", "s", "Time since the run's start."),
    Signal("x", "m", "True position x of the robot (its chassis frame's origin)."),
    Signal("y", "m", "True position y."),
    Signal("theta", "rad", "True heading, continuous (not wrapped)."),
    Signal("x_ref", "m", "The reference's x at t."),
    Signal("y_ref", "m", "The reference's y at t."),
    Signal("theta_ref", "rad", "The reference's heading at t."),
    Signal("position_error", "m", "Distance from the robot to the reference position."),
    Signal("heading_error", "rad", "theta - theta_ref wrapped to (-pi, pi]."),
    Signal(
        "along_error",
        "m",
        "The position error along the reference's heading (positive: the robot is ahead of the reference).",
    ),
    Signal(
        "lateral_error",
        "m",
        "The position error across the reference's heading (positive: the robot is to the reference's left); "
        "for a tracking reference, the cross-track error.",
    ),
    Signal("u", "m/s", "Commanded forward speed, the input held from t."),
    Signal("w", "rad/s", "Commanded turn rate, the input held from t."),
)
"""The signals of every run, on either plant."""

PLANT_SIGNALS: tuple[Signal, ...] = (
    Signal("u_achieved", "m/s", "The chassis' forward speed at the plant step that ends at t (MuJoCo only)."),
    Signal("w_achieved", "rad/s", "The chassis' turn rate at the plant step that ends at t (MuJoCo only)."),
    Signal(
        "tilt",
        "rad",
        "Largest of |roll| and |pitch| of the chassis over the plant steps of the sample interval that ends "
        "at t (the first step's at t = 0; MuJoCo only).",
    ),
    Signal(
        "wheel_slip",
        "m/s",
        "Largest contact-point slip speed of the two wheels over the plant steps of the sample interval that "
        "ends at t (the first step's at t = 0; MuJoCo only).",
    ),
)
"""The MuJoCo plant's own signals (it reports them per plant step: :meth:`MujocoPlant.signals`)."""

_PEAK = {"tilt", "wheel_slip"}
"""Plant signals reduced to the grid by their largest value over each interval (the others: the step's value)."""


def available(plant_type: str) -> tuple[Signal, ...]:
    """The signals a run on the plant ``plant_type`` has."""
    return SIGNALS + (PLANT_SIGNALS if plant_type == "mujoco" else ())


def monitor_period(dt: float) -> float:
    """The monitor period in [s] of a controller sampled every ``dt`` [s]: the smallest whole number of its
    samples that is at least :data:`MIN_PERIOD` (``dt`` itself from 20 ms up)."""
    return dt * max(1, math.ceil(MIN_PERIOD / dt - 1e-9))


def control_grid(duration: float, dt: float) -> np.ndarray:
    """The sample times t_k = k * dt, k = 0 .. round(duration / dt), in [s] (``dt``: the monitor period)."""
    return np.arange(round(duration / dt) + 1) * dt


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    wrapped = np.mod(angle + np.pi, 2 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def run_signals(
    duration: float,
    dt: float,
    every: int,
    poses: np.ndarray,
    refs: np.ndarray,
    commands: np.ndarray,
    plant_steps: Mapping[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Every signal of a run on its control grid (see the module's doc for the grid and an early end).

    Args:
        duration: The run's planned duration in [s].
        dt: The monitor period in [s] (:func:`monitor_period`), a whole number of control samples.
        every: Plant steps per monitor period.
        poses: Plant-rate true poses from t = 0, (N + 1, 3) [m, m, rad].
        refs: The reference poses at the same times, (N + 1, 3).
        commands: The input held from each monitor sample, (K, 2) [m/s, rad/s] (every control sample's, where
            the monitor period is the control sample time).
        plant_steps: The plant's own signals per plant step (N,) (step i ends at poses[i + 1]), by name; None
            for a plant without them.

    Returns:
        Each signal's samples, (round(duration / dt) + 1,), by name.
    """
    t = control_grid(duration, dt)
    n = len(t)
    reached = min((len(poses) - 1) // every + 1, n)  # grid points the plant reached
    index = np.minimum(np.arange(n), reached - 1) * every
    pose, ref = poses[index], refs[index]
    dx, dy = pose[:, 0] - ref[:, 0], pose[:, 1] - ref[:, 1]
    c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
    held = np.zeros((n, 2))
    if len(commands):
        held[:] = commands[np.minimum(np.arange(n), len(commands) - 1)]
    out = {
        "t": t,
        "x": pose[:, 0],
        "y": pose[:, 1],
        "theta": pose[:, 2],
        "x_ref": ref[:, 0],
        "y_ref": ref[:, 1],
        "theta_ref": ref[:, 2],
        "position_error": np.hypot(dx, dy),
        "heading_error": _wrap(pose[:, 2] - ref[:, 2]),
        "along_error": c * dx + s * dy,
        "lateral_error": -s * dx + c * dy,
        "u": held[:, 0],
        "w": held[:, 1],
    }
    for name, steps in (plant_steps or {}).items():
        out[name] = _on_grid(np.asarray(steps, dtype=float), every, n, name in _PEAK)
    return out


def _on_grid(steps: np.ndarray, every: int, n: int, peak: bool) -> np.ndarray:
    """Per-step values (step i ends at (i + 1) plant steps) on the grid of ``n`` samples: the step that ends at
    each sample, or with ``peak`` the largest over the interval that ends there; the first step's at t = 0; the
    last value held past an early end (zeros for a run without a step)."""
    if not len(steps):
        return np.zeros(n)
    out = np.empty(n)
    out[0] = steps[0]
    for k in range(1, n):
        lo, hi = (k - 1) * every, min(k * every, len(steps))
        if lo >= len(steps):
            out[k] = out[k - 1]
        else:
            out[k] = steps[lo:hi].max() if peak else steps[hi - 1]
    return out
