"""The closed loop: plant, controller, reference and logger joined, sampled with a zero-order hold."""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from nlmpc_mj.config.load import config_to_dict
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers import CONTROLLERS, Controller, make_controller
from nlmpc_mj.controllers.base import ControllerOutputError, check_output
from nlmpc_mj.estimation import make_observer
from nlmpc_mj.loggers import Logger, NullLogger
from nlmpc_mj.metrics import compute_metrics, estimation_metrics, run_warnings
from nlmpc_mj.plants import Plant, make_plant
from nlmpc_mj.references import Reference, make_reference
from nlmpc_mj.requirements.signals import PLANT_SIGNALS, available, monitor_period, run_signals
from nlmpc_mj.requirements.stl import monitor
from nlmpc_mj.requirements.verdict import evaluate
from nlmpc_mj.result import ControlTrace, Metrics, Result


def build_controller(config: ExperimentConfig) -> tuple[Reference, Controller]:
    """The reference and the controller of a config, built once: a plug-in that does not build is a
    ConfigError here, before a run writes anything."""
    horizon = config.controller.prediction_horizon * config.control_dt
    reference = make_reference(config.reference, config.duration + horizon + 1.0)
    return reference, make_controller(config, reference)


def run_experiment(
    config: ExperimentConfig,
    logger: Logger | None = None,
    should_stop: Callable[[], bool] | None = None,
    built: tuple[Reference, Controller] | None = None,
) -> Result:
    """Run one experiment from its config and return its metrics and trajectories.

    Args:
        config: A validated config (see :func:`nlmpc_mj.load_config`).
        logger: Where to send samples as they happen; nothing by default.
        should_stop: Polled every control sample; True ends the run as "interrupted" (the CLI sets it
            on SIGINT and SIGTERM).
        built: The config's reference and controller, if already built (:func:`build_controller`).
    """
    reference, controller = built if built is not None else build_controller(config)
    plant = make_plant(config)
    return simulate(config, plant, controller, reference, logger or NullLogger(), should_stop)


def simulate(
    cfg: ExperimentConfig,
    plant: Plant,
    controller: Controller,
    reference: Reference,
    logger: Logger,
    should_stop: Callable[[], bool] | None = None,
) -> Result:
    """Drive ``plant`` with ``controller`` for ``cfg.duration`` and collect the result.

    The controller samples every ``cfg.control_dt`` and its input is held in between (:class:`SampleHold`);
    the plant reports poses at its own timestep, which the metrics integrate.

    Every ``compute`` result is checked (:func:`~nlmpc_mj.controllers.base.check_output`): a pair, the input
    of shape (2,) and finite, the record a SolveRecord or None. A violation ends the run at that sample (not
    applied) with status "error" and a one-line reason naming the controller, the sample and the problem. A
    plug-in's input outside the bounds is clipped to them and counted (``inputs_clipped``); a shipped
    controller's is applied as it is (the paper's unsaturated feedback laws) and counted by
    ``input_bound_violations``. Any other exception also ends the run as "error", its traceback kept in
    ``Result.traceback`` (``error.txt`` beside metrics.json).

    The metrics' ``time_split`` divides the run's wall time [s] into "physics" (the plant's apply and
    advance, with its per-step state copies and statistics), "solver" (``controller.compute``) and
    "other" (measuring, logging, bookkeeping); for a plant that reports it (``step_time``),
    "physics_step" is the part of "physics" spent inside the simulator's own stepping.
    """
    observer = make_observer(cfg)
    hold = SampleHold(plant, cfg.control_dt, cfg.plant.mismatch.computation_delay, logger)
    samples = round(cfg.duration / cfg.control_dt)
    control = ControlTrace()
    times: list[np.ndarray] = [np.zeros(1)]
    poses: list[np.ndarray] = [plant.pose()[None, :]]
    status, reason, trace = "completed", None, None
    solver = 0.0
    lower, upper = np.array(cfg.controller.input_lower), np.array(cfg.controller.input_upper)
    clip = cfg.controller.type not in CONTROLLERS.shipped()
    clipped = 0
    step_time = plant.step_time
    plant_signals = plant_signals_named(cfg)
    if plant_signals and hasattr(plant, "keep_step_signals"):
        plant.keep_step_signals = True  # the MuJoCo plant keeps its per-step signals for the requirements
    start = time.perf_counter()
    try:
        logger.begin(cfg, reference, plant)  # set-up, like building plant and controller: not timed
        start = time.perf_counter()
        for k in range(samples):
            t = hold.time(k)
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
            measured = plant.measure()
            increments = plant.odometry()
            seen = measured
            if observer is not None:
                estimate = observer.update(k * hold.every, measured, increments)
                control.estimates.append(estimate)
                logger.estimate(t, measured, estimate)
                seen = estimate.state
                if observer.adapts:
                    adapt(controller, observer.input_map())
            solve_start = time.perf_counter()
            output = controller.compute(t, seen)
            solve_time = time.perf_counter() - solve_start
            solver += solve_time
            try:
                checked = check_output(output, lower, upper, clip)
            except ControllerOutputError as exc:
                status, reason = "error", f"{type(controller).__name__}.compute at sample {k} (t = {t:g} s): {exc}"
                logger.event(t, "critical", f"run ended by a bad controller output: {reason}")
                break
            command, record = checked.command, checked.record
            clipped += checked.clipped
            lag = hold.lag(solve_time)
            if observer is not None:
                observer.sent(command, k * hold.every + lag, solve_time)
            ref = reference.state(t)
            control.t.append(t)
            control.pose.append(poses[-1][-1].copy())
            control.measured.append(measured)
            control.command.append(command)
            control.ref.append(ref)
            control.records.append(record)
            logger.control(t, poses[-1][-1], command, ref, record)
            if record is not None and not record.success:
                logger.event(t, "warn", f"solver failure at t={t:.3f} s: {record.status}")
            step_times, stepped = hold.step(k, command, lag)
            times.append(step_times)
            poses.append(stepped)
            if plant.failure is not None:
                status, reason = "failed", plant.failure
                logger.event(float(step_times[-1]) if len(step_times) else t, "error", f"plant failed: {reason}")
                break
    except KeyboardInterrupt:  # SIGINT, or SIGTERM turned into it by the CLI: keep what was done
        status, reason = "interrupted", "interrupted (SIGINT or SIGTERM)"
        logger.event(control.t[-1] if control.t else 0.0, "warn", "run interrupted")
    except Exception as exc:  # a bug or an unexpected library error: end the run, keep its record and traceback
        status, reason, trace = "error", f"{type(exc).__name__}: {exc}", traceback.format_exc()
        logger.event(control.t[-1] if control.t else 0.0, "critical", f"run ended by an error: {reason}")
    finally:
        wall = time.perf_counter() - start
        physics = hold.physics_time
        split = {"physics": physics, "solver": solver, "other": max(wall - physics - solver, 0.0)}
        step_time_end = plant.step_time
        if step_time is not None and step_time_end is not None:
            split["physics_step"] = step_time_end - step_time
        all_times = np.concatenate(times)
        all_poses = np.concatenate(poses)
        refs = reference.state(all_times)
        plant_metrics = plant.metrics()
        metrics: Metrics = {
            **compute_metrics(cfg, control, all_times, all_poses, refs, wall),
            **plant_metrics,
            "computation_overruns": hold.overruns,
            "inputs_clipped": clipped,
            "time_split": split,
            "status": status,
            "failure_reason": reason,
            "warnings": run_warnings(control, plant_metrics),
            "config": config_to_dict(cfg),
        }
        if observer is not None:
            metrics["estimation"] = estimation_metrics(control, observer.failures)
        if cfg.requirements:
            metrics["requirements"] = run_requirements(cfg, plant, control, all_poses, refs, hold.every, plant_signals)  # type: ignore[typeddict-item]
        logger.end(metrics)
    return Result(cfg, metrics, control, all_times, all_poses, refs, trace)


def run_requirements(
    cfg: ExperimentConfig,
    plant: Plant,
    control: ControlTrace,
    poses: np.ndarray,
    refs: np.ndarray,
    every: int,
    plant_signals: bool,
) -> dict[str, dict[str, Any]]:
    """The config's requirements evaluated on the run's signals (metrics.json's ``requirements``); the plant's own
    signals are read where ``plant_signals`` (:func:`plant_signals_named`)."""
    steps = getattr(plant, "step_signals", None) if plant_signals else None  # MuJoCo's own signals
    period = monitor_period(cfg.control_dt)
    stride = round(period / cfg.control_dt)
    samples = run_signals(
        cfg.duration,
        period,
        every * stride,
        poses,
        refs,
        np.array(control.command).reshape(-1, 2)[::stride],
        steps() if steps is not None else None,
    )
    known = tuple(s.name for s in available(cfg.plant.type))
    return evaluate(dict(cfg.requirements), known, period, samples)


def plant_signals_named(cfg: ExperimentConfig) -> bool:
    """Whether a requirement of the config names one of the plant's own signals (tilt, wheel slip, ...)."""
    if not cfg.requirements:
        return False
    known = tuple(s.name for s in available(cfg.plant.type))
    own = {s.name for s in PLANT_SIGNALS}
    period = monitor_period(cfg.control_dt)
    return any(own & set(monitor(f, known, period).signals) for f in cfg.requirements.values())


class SampleHold:
    """The plant's side of each control sample: the input held before it over the computation delay, then the
    new input until the next sample (zero-order hold), the poses logged as the plant reports them.

    :func:`simulate` and the Gymnasium env (:mod:`nlmpc_mj.gym`) step the plant through it.

    Args:
        plant: The plant to step.
        control_dt: The sample time [s], a whole number of the plant's timesteps.
        delay: ``plant.mismatch.computation_delay``: a delay [s], or "measured" (the controller's compute time).
        logger: Where the stepped poses go (:meth:`~nlmpc_mj.loggers.Logger.interval`); nothing by default.
    """

    def __init__(self, plant: Plant, control_dt: float, delay: float | str, logger: Logger | None = None) -> None:
        self.plant = plant
        self.h = plant.timestep
        self.every = round(control_dt / self.h)
        """Plant steps per control sample."""
        self.delay = delay
        self.logger = logger or NullLogger()
        self.overruns = 0
        """Samples whose measured computation took longer than the sample."""
        self.physics_time = 0.0
        """Wall time [s] spent in the plant's apply and advance."""

    def time(self, k: int) -> float:
        """The time [s] of control sample ``k``."""
        return k * self.every * self.h

    def lag(self, compute_time: float = 0.0) -> int:
        """Plant steps the old input holds before a new one computed in ``compute_time`` [s] applies
        (:func:`delay_steps`; an overrun is counted)."""
        if self.delay == 0:
            return 0
        lag = delay_steps(self.delay, compute_time, self.h, self.every)
        self.overruns += lag.overrun
        return lag.steps

    def step(self, k: int, command: np.ndarray, lag: int) -> tuple[np.ndarray, np.ndarray]:
        """Step the plant over sample ``k``: the old input for ``lag`` steps, then ``command`` [u, w] for the rest
        (none once the plant has failed). Returns the times [s] and true poses after each step, (n,) and (n, 3).
        """
        plant = self.plant
        start = time.perf_counter()
        stepped = plant.advance(lag) if lag else None
        if plant.failure is None:
            plant.apply(command)
            held = plant.advance(self.every - lag)
            stepped = held if stepped is None else np.concatenate([stepped, held])  # no copy without a delay
        elif stepped is None:
            stepped = np.empty((0, 3))
        self.physics_time += time.perf_counter() - start
        step_times = self.time(k) + self.h * np.arange(1, len(stepped) + 1)
        self.logger.interval(step_times, stepped, plant)
        return step_times, stepped


def adapt(controller: Controller, matrix: np.ndarray) -> None:
    """Give the controller's prediction model the estimated input map (a controller that adapts has
    ``set_input_map``; the loader allows estimated parameters only for the NLMPC)."""
    set_map = getattr(controller, "set_input_map", None)
    if set_map is None:
        raise TypeError(f"{type(controller).__name__} cannot use estimated parameters (no set_input_map)")
    set_map(matrix)


@dataclass(frozen=True)
class _Lag:
    steps: int
    overrun: bool


def delay_steps(delay: float | str, compute_time: float, h: float, every: int) -> _Lag:
    """Plant steps before a new input applies: a fixed delay, or the measured compute time.

    A measured time longer than the sample is cut to the sample (the input then applies at the next
    sample) and counted as an overrun.
    """
    seconds = compute_time if delay == "measured" else float(delay)
    steps = int(np.ceil(seconds / h - 1e-9))
    return _Lag(min(steps, every), steps > every)
