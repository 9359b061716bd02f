"""The closed loop: plant, controller, reference and logger joined, sampled with a zero-order hold."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from nlmpc_mj.config.load import config_to_dict
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers import Controller, make_controller
from nlmpc_mj.estimation import make_observer
from nlmpc_mj.loggers import Logger, NullLogger
from nlmpc_mj.metrics import compute_metrics, estimation_metrics, run_warnings
from nlmpc_mj.plants import Plant, make_plant
from nlmpc_mj.references import Reference, make_reference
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

    The controller samples every ``cfg.control_dt`` and its input is held in between; the plant
    reports poses at its own timestep, which the metrics integrate.

    The metrics' ``time_split`` divides the run's wall time [s] into "physics" (the plant's apply and
    advance, with its per-step state copies and statistics), "solver" (``controller.compute``) and
    "other" (measuring, logging, bookkeeping); for a plant that reports it (``step_time``),
    "physics_step" is the part of "physics" spent inside the simulator's own stepping.
    """
    h = plant.timestep
    observer = make_observer(cfg)
    every = round(cfg.control_dt / h)
    samples = round(cfg.duration / cfg.control_dt)
    control = ControlTrace()
    times: list[np.ndarray] = [np.zeros(1)]
    poses: list[np.ndarray] = [plant.pose()[None, :]]
    status, reason = "completed", None
    delay = cfg.plant.mismatch.computation_delay
    overruns = 0
    physics = solver = 0.0
    step_time = plant.step_time
    start = time.perf_counter()
    try:
        logger.begin(cfg, reference, plant)  # set-up, like building plant and controller: not timed
        start = time.perf_counter()
        for k in range(samples):
            t = k * every * h
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
            measured = plant.measure()
            increments = plant.odometry()
            seen = measured
            if observer is not None:
                estimate = observer.update(k * every, measured, increments)
                control.estimates.append(estimate)
                logger.estimate(t, measured, estimate)
                seen = estimate.state
                if observer.adapts:
                    adapt(controller, observer.input_map())
            solve_start = time.perf_counter()
            command, record = controller.compute(t, seen)
            solve_time = time.perf_counter() - solve_start
            solver += solve_time
            lag = _NO_LAG if delay == 0 else delay_steps(delay, solve_time, h, every)
            overruns += lag.overrun
            if observer is not None:
                observer.sent(command, k * every + lag.steps, solve_time)
            ref = reference.state(t)
            control.t.append(t)
            control.pose.append(poses[-1][-1].copy())
            control.measured.append(measured)
            control.command.append(np.asarray(command, dtype=float))
            control.ref.append(ref)
            control.records.append(record)
            logger.control(t, poses[-1][-1], command, ref, record)
            if record is not None and not record.success:
                logger.event(t, "warn", f"solver failure at t={t:.3f} s: {record.status}")
            # The old input holds while the new one is computed (computation delay), then the new one.
            physics_start = time.perf_counter()
            stepped = plant.advance(lag.steps) if lag.steps else None
            if plant.failure is None:
                plant.apply(command)
                held = plant.advance(every - lag.steps)
                stepped = held if stepped is None else np.concatenate([stepped, held])
            elif stepped is None:
                stepped = np.empty((0, 3))
            physics += time.perf_counter() - physics_start
            step_times = t + h * np.arange(1, len(stepped) + 1)
            times.append(step_times)
            poses.append(stepped)
            logger.interval(step_times, stepped, plant)
            if plant.failure is not None:
                status, reason = "failed", plant.failure
                logger.event(float(step_times[-1]) if len(step_times) else t, "error", f"plant failed: {reason}")
                break
    except KeyboardInterrupt:  # SIGINT, or SIGTERM turned into it by the CLI: keep what was done
        status, reason = "interrupted", "interrupted (SIGINT or SIGTERM)"
        logger.event(control.t[-1] if control.t else 0.0, "warn", "run interrupted")
    except Exception as exc:  # a bug or an unexpected library error: end the run, keep its record
        status, reason = "error", f"{type(exc).__name__}: {exc}"
        logger.event(control.t[-1] if control.t else 0.0, "critical", f"run ended by an error: {reason}")
    finally:
        wall = time.perf_counter() - start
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
            "computation_overruns": overruns,
            "time_split": split,
            "status": status,
            "failure_reason": reason,
            "warnings": run_warnings(control, plant_metrics),
            "config": config_to_dict(cfg),
        }
        if observer is not None:
            metrics["estimation"] = estimation_metrics(control, observer.failures)
        logger.end(metrics)
    return Result(cfg, metrics, control, all_times, all_poses, refs)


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


_NO_LAG = _Lag(0, False)


def delay_steps(delay: float | str, compute_time: float, h: float, every: int) -> _Lag:
    """Plant steps before a new input applies: a fixed delay, or the measured compute time.

    A measured time longer than the sample is cut to the sample (the input then applies at the next
    sample) and counted as an overrun.
    """
    seconds = compute_time if delay == "measured" else float(delay)
    steps = int(np.ceil(seconds / h - 1e-9))
    return _Lag(min(steps, every), steps > every)
