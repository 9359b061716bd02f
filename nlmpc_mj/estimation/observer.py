"""What the controller sees: the measurement, filtered, and predicted over the delays it believes in.

Each sample the loop gives the observer the measured pose and the wheel increments of the plant steps
since the last sample. With an estimator, the filter runs ``assumed_delay`` behind the present (the
measurement it fuses is that old): it dead-reckons the increments up to then and fuses the measurement.
With ``delay_compensation``, the pose is then predicted to the present over the delay, by the odometry
(with the estimated scales) where there is an estimator and by the inputs already sent where there is
none; and with ``computation_delay = "measured"`` on over the last solve's time with the input that holds
meanwhile, to where the robot will be when the new input applies. The filter is the one ``estimator.type``
names in :data:`~nlmpc_mj.estimation.filters.ESTIMATORS`. docs/estimation.md states the method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlmpc_mj.config.schema import ESTIMATED_PARAMETERS, ExperimentConfig
from nlmpc_mj.drive import NOMINAL_SCALES, input_map
from nlmpc_mj.estimation.filters import Filter, make_filter
from nlmpc_mj.estimation.odometry import integrate, pieces
from nlmpc_mj.unicycle import exact_step_scalar

SETTLE_TIME = 0.02
"""[s] after a command starts to apply at which odometry starts a new arc: about two time constants of the
robot's wheel-speed loop (docs/mujoco_plant.md), after which the wheels turn at nearly constant speed."""


@dataclass(frozen=True)
class Estimate:
    """One sample's estimate.

    Attributes:
        state: The pose the controller is given [x, y, theta] (predicted to when the input applies).
        filtered: The filter's pose at its own (delayed) time, or the measurement without a filter.
        parameters: The estimated parameters by name (those in ``estimator.estimate``).
    """

    state: np.ndarray
    filtered: np.ndarray
    parameters: dict[str, float]


class Observer:
    """The state estimate and delay compensation between the plant's sensors and the controller.

    Args:
        cfg: The run's config (estimator, controller.delay_compensation and assumed_delay, the plant's
            timestep, the initial input).
        radius: The robot's nominal wheel radius [m].
        track: The robot's nominal track width [m].
    """

    def __init__(self, cfg: ExperimentConfig, radius: float, track: float) -> None:
        ctrl = cfg.controller
        self.radius, self.track = radius, track
        self.h = cfg.plant.timestep
        self.cfg = cfg.estimator
        self.compensate = ctrl.delay_compensation
        self.lag = round((ctrl.assumed_delay or 0.0) / self.h) if self.compensate else 0
        self.measured_compute = self.compensate and cfg.plant.mismatch.computation_delay == "measured"
        self.filter: Filter | None = None
        self.started = False  # the filter is built at the first measurement (none's is None)
        self.increments = np.zeros((0, 2))  # each plant step's from step ``origin`` on
        self.origin = 0
        self.filtered_to = 0  # the filter's time, in plant steps
        self.commands: list[tuple[int, np.ndarray]] = [(0, np.zeros(2))]  # (first step, command) as applied
        self.last_solve = 0.0
        self.settle = max(1, round(SETTLE_TIME / self.h))

    @property
    def failures(self) -> int:
        """The filter's failed samples so far (0 without a filter)."""
        return self.filter.failures if self.filter is not None else 0

    @property
    def adapts(self) -> bool:
        """The estimator estimates model parameters."""
        return bool(self.cfg.estimate)

    def scales(self) -> np.ndarray:
        """(sL, sR, sB) as estimated (1 where not)."""
        return self.filter.scales if self.filter is not None else NOMINAL_SCALES.copy()

    def input_map(self) -> np.ndarray:
        """The commanded-to-achieved (u, w) map of the estimated robot (:func:`nlmpc_mj.drive.input_map`)."""
        return input_map(self.scales(), self.track)

    def update(self, step: int, measured: np.ndarray, increments: np.ndarray) -> Estimate:
        """The estimate at plant step ``step`` (the sample's time / timestep) from the measurement and the
        wheel increments (n, 2) [rad] of the steps since the last update."""
        self.increments = np.concatenate([self.increments, np.asarray(increments, dtype=float).reshape(-1, 2)])
        target = max(0, step - self.lag)
        if not self.started:
            self.filter = make_filter(self.cfg, self.radius, self.track, self.h, measured)
            self.started = True
        elif self.filter is not None:
            sums, steps = self._arcs(self.filtered_to, target)
            self.filter.predict(sums, steps)
            self.filter.correct(measured)
        filtered = self.filter.pose if self.filter is not None else np.asarray(measured, dtype=float).copy()
        self.filtered_to = target
        state = filtered
        if self.compensate:
            state = self._forward(state, target, step)
            if self.measured_compute and self.last_solve > 0:
                state = exact_step_scalar(state, self.input_map() @ self._command_at(step), self.last_solve)
        self._forget_before(target)
        names = [ESTIMATED_PARAMETERS[i] for i in (self.filter.estimated if self.filter else [])]
        values = self.scales()
        parameters = {name: float(values[ESTIMATED_PARAMETERS.index(name)]) for name in names}
        return Estimate(state, filtered, parameters)

    def sent(self, command: np.ndarray, first_step: int, solve_time: float) -> None:
        """The command the loop applies from plant step ``first_step`` on, and the solve's wall time [s]."""
        self.commands.append((first_step, np.asarray(command, dtype=float).copy()))
        self.last_solve = solve_time

    def _forward(self, pose: np.ndarray, start: int, end: int) -> np.ndarray:
        """The pose at step ``end`` from the pose at step ``start``: by odometry with an estimator, else by the
        commands applied between (each an exact unicycle arc)."""
        if end <= start:
            return pose
        if self.filter is not None:
            return integrate(pose, self._arcs(start, end)[0], self.scales(), self.radius, self.track).pose
        for begin, stop, command in self._pieces(start, end):
            pose = exact_step_scalar(pose, command, (stop - begin) * self.h)
        return pose

    def _arcs(self, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        """The wheel increments of steps [start, end) summed into arcs: split where a command starts to apply,
        and again SETTLE steps later, when the wheels have caught up with it; and each arc's steps."""
        splits = sorted(
            {at - start for first, _ in self.commands[1:] for at in (first, first + self.settle) if start < at < end}
        )
        bounds = np.array([0, *splits, end - start])
        return pieces(self.increments[start - self.origin : end - self.origin], splits), np.diff(bounds)

    def _forget_before(self, step: int) -> None:
        """Drop the increments and commands no later prediction reaches (every one starts at or after the
        filter's time): the observer's memory stays the delay's, not the run's."""
        if step > self.origin:
            self.increments = self.increments[step - self.origin :]
            self.origin = step
        keep = max(i for i, (first, _) in enumerate(self.commands) if first <= step) if self.commands else 0
        if keep > 0:
            self.commands = self.commands[keep:]

    def _pieces(self, start: int, end: int) -> list[tuple[int, int, np.ndarray]]:
        pieces = []
        for i, (first, command) in enumerate(self.commands):
            last = self.commands[i + 1][0] if i + 1 < len(self.commands) else end
            begin, stop = max(first, start), min(last, end)
            if stop > begin:
                pieces.append((begin, stop, command))
        return pieces

    def _command_at(self, step: int) -> np.ndarray:
        current = self.commands[0][1]
        for first, command in self.commands:
            if first <= step:
                current = command
        return current
