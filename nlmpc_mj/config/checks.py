"""Cross-field checks: each raises the ConfigError of the key to change, said from each key's side.

They run on a built config, in the order of :data:`CHECKS` (the first problem found is the one reported),
after the loader or :func:`~nlmpc_mj.config.variants.with_values` has resolved the defaults that follow from
other keys and the robot's limits. A problem between keys is reported against the key the user set
(:meth:`Origin.blame <nlmpc_mj.config.origin.Origin.blame>`): a ``--set`` or a variant first, then a key the
file gives, then the first key (a default).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Sequence

import numpy as np

from nlmpc_mj import robot
from nlmpc_mj.config.expression import compile_expression
from nlmpc_mj.config.origin import Origin
from nlmpc_mj.config.schema import (
    ESTIMATED_PARAMETERS,
    ControllerConfig,
    ExperimentConfig,
    MismatchConfig,
    MpcOptions,
)

__all__ = ["CHECKS", "EARLY_CHECKS", "MAX_PLANT_STEPS", "run_checks"]

_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
_REQUIREMENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
MAX_PLANT_STEPS = 1e8
"""Largest number of plant steps a run may take."""
Check = Callable[[ExperimentConfig, Origin], None]
"""A cross-field check: raises the ConfigError of the key to change."""


def _check_control_horizon(cfg: ExperimentConfig, origin: Origin) -> None:
    ctrl = cfg.controller
    if not isinstance(ctrl, MpcOptions):
        return
    m, p = ctrl.control_horizon, ctrl.prediction_horizon
    if m > p:
        raise origin.blame(
            {
                "controller.control_horizon": f"must be <= prediction_horizon ({p}), got {m}",
                "controller.prediction_horizon": f"must be >= control_horizon ({m}), got {p}",
            }
        )


def _check_sample_time(cfg: ExperimentConfig, origin: Origin) -> None:
    """controller.dt is a whole number of plant steps."""
    dt, step = cfg.controller.dt, cfg.plant.timestep
    ratio = dt / step
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise origin.blame(
            {
                "controller.dt": f"must be a whole multiple of plant.timestep ({step}), got {dt}",
                "plant.timestep": f"must divide controller.dt ({dt}) a whole number of times, got {step}",
            }
        )


def _check_position_box(cfg: ExperimentConfig, origin: Origin) -> None:
    box = getattr(cfg.controller, "position_box", None)
    if box is not None and not (box[0] < box[1] and box[2] < box[3]):
        raise origin.error("controller.position_box", "expected [x_min, x_max, y_min, y_max], min < max")


def _check_bounds_contain_zero(cfg: ExperimentConfig, origin: Origin) -> None:
    """An MPC must always be allowed to stop."""
    ctrl = cfg.controller
    for key, bounds in (("controller.u_bounds", ctrl.u_bounds), ("controller.w_bounds", ctrl.w_bounds)):
        if ctrl.is_mpc and not bounds[0] <= 0.0 <= bounds[1]:
            raise origin.blame(
                {
                    key: f"must contain 0 (stopping is always allowed), got {list(bounds)}",
                    "controller.type": f"{ctrl.type} needs {key} to contain 0 (stopping is always allowed), "
                    f"got {list(bounds)}",
                }
            )


def _check_feedback_law_reference(cfg: ExperimentConfig, origin: Origin) -> None:
    """The feedback laws stabilise a setpoint; only the MPCs track."""
    ctrl = cfg.controller
    if ctrl.is_feedback_law and cfg.reference.type != "setpoint":
        raise origin.blame(
            {
                "controller.type": f"{ctrl.type} stabilises a setpoint only; use reference.type = 'setpoint'",
                "reference.type": f"controller.type {ctrl.type!r} stabilises a setpoint only, not a "
                f"{cfg.reference.type}; use 'setpoint', or an MPC (nlmpc or linearised) to track",
            }
        )


def _check_duration(cfg: ExperimentConfig, origin: Origin) -> None:
    """The run is a whole number of samples, at least one."""
    dt, duration = cfg.controller.dt, cfg.duration
    if duration < dt:
        raise origin.blame(
            {
                "duration": f"must be at least one sample of controller.dt ({dt} s), got {duration}",
                "controller.dt": f"must be <= duration ({duration} s), got {dt}",
            }
        )
    samples = duration / dt
    if abs(samples - round(samples)) > 1e-9 * samples:
        raise origin.blame(
            {
                "duration": f"must be a whole number of samples of controller.dt ({dt} s), got {duration}",
                "controller.dt": f"must divide duration ({duration} s) into whole samples, got {dt}",
            }
        )


def _check_plant_steps(cfg: ExperimentConfig, origin: Origin) -> None:
    step, duration = cfg.plant.timestep, cfg.duration
    if duration / step > MAX_PLANT_STEPS:
        limit = f"{MAX_PLANT_STEPS:.0e} plant steps"
        raise origin.blame(
            {
                "duration": f"must be <= {MAX_PLANT_STEPS * step:g} s ({limit} of plant.timestep {step} s), "
                f"got {duration}",
                "plant.timestep": f"must be >= {duration / MAX_PLANT_STEPS:g} s (duration / timestep <= {limit} "
                f"for duration {duration} s), got {step}",
            }
        )


def _check_accel_max(cfg: ExperimentConfig, origin: Origin) -> None:
    """The dynamic model must be allowed to accelerate (accel_max = "robot" is 0 for a dt too short)."""
    ctrl = cfg.controller
    if not isinstance(ctrl, ControllerConfig):
        return
    if ctrl.model == "dynamic" and ctrl.accel_max is not None and min(ctrl.accel_max) <= 0:
        settle = f"the wheels' velocity loop needs {robot.limits(cfg.plant.robot).settling_time:.3g} s to settle"
        raise origin.blame(
            {
                "controller.accel_max": f"'robot' allows no acceleration in a sample of {ctrl.dt} s ({settle}); "
                "use a longer dt or numbers",
                "controller.dt": f"must be longer for accel_max = 'robot': it allows no acceleration in a sample "
                f"of {ctrl.dt} s ({settle}); got {ctrl.dt}",
            }
        )


def _check_weight_growth(cfg: ExperimentConfig, origin: Origin) -> None:
    ctrl = cfg.controller
    if not isinstance(ctrl, MpcOptions):
        return
    growth = math.log10(ctrl.weight_growth)
    if (ctrl.prediction_horizon - 1) * growth > 300:
        longest = int(300 / growth) + 1
        raise origin.blame(
            {
                "controller.weight_growth": "weight_growth^(p-1) overflows; use a smaller value",
                "controller.prediction_horizon": f"weight_growth^(p-1) overflows at weight_growth "
                f"{ctrl.weight_growth}; must be <= {longest}, got {ctrl.prediction_horizon}",
            }
        )


def _check_mismatch(cfg: ExperimentConfig, origin: Origin) -> None:
    """Plant and mismatch keys that need the physical plant, and delays that fit the sample time."""
    mis, dt = cfg.plant.mismatch, cfg.controller.dt
    if cfg.plant.type != "mujoco":
        for f in dataclasses.fields(cfg.plant):  # plant keys of MuJoCo's own (the integrator)
            if f.metadata.get("mujoco") and getattr(cfg.plant, f.name) != f.default:
                key = f"plant.{f.name}"
                raise origin.blame(
                    {
                        key: "needs plant.type = 'mujoco'",
                        "plant.type": f"{cfg.plant.type!r} cannot apply {key}; use 'mujoco', or leave {key} default",
                    }
                )
        nominal = MismatchConfig()
        for f in dataclasses.fields(mis):
            if (f.metadata.get("mujoco") and getattr(mis, f.name) != getattr(nominal, f.name)) or (
                f.name == "push" and mis.push is not None
            ):
                key = f"plant.mismatch.{f.name}"
                raise origin.blame(
                    {
                        key: "needs plant.type = 'mujoco'",
                        "plant.type": f"{cfg.plant.type!r} cannot apply {key}; use 'mujoco', or leave {key} nominal",
                    }
                )
    delay = mis.computation_delay
    if isinstance(delay, float) and delay > dt:
        raise origin.blame(
            {
                "plant.mismatch.computation_delay": f"must be <= controller.dt ({dt} s), got {delay}",
                "controller.dt": f"must be >= plant.mismatch.computation_delay ({delay} s), got {dt}",
            }
        )
    for key in ("measurement_delay", "actuation_delay"):
        if getattr(mis, key) > 1.0:
            raise origin.error(f"plant.mismatch.{key}", f"must be <= 1 s, got {getattr(mis, key)}")


def _check_name(cfg: ExperimentConfig, origin: Origin) -> None:
    """The name becomes a directory name: no path separators, no leading dot."""
    if not _NAME.fullmatch(cfg.name):
        raise origin.error("name", f"must be letters, digits, '_', '-' or '.', not starting with '.', got {cfg.name!r}")


def _check_reference(cfg: ExperimentConfig, origin: Origin) -> None:
    """Velocity-reference expressions must be finite over the run and the horizon after it."""
    ref = cfg.reference
    if ref.type != "velocity":
        return
    horizon = cfg.controller.prediction_horizon * cfg.controller.dt
    t = np.linspace(0.0, cfg.duration + horizon, 2001)
    for key in ("u_r", "w_r"):
        values = compile_expression(getattr(ref, key))(t)
        if not np.all(np.isfinite(values)):
            bad = float(t[~np.isfinite(values)][0])
            problems = {f"reference.{key}": f"is not finite at t = {bad:g} s"}
            if bad > 0:
                problems["duration"] = (
                    f"runs reference.{key} to t = {bad:g} s (with the horizon of {horizon:g} s after it), where it "
                    "is not finite"
                )
            raise origin.blame(problems)


def _check_requirements(cfg: ExperimentConfig, origin: Origin) -> None:
    """Each requirement a formula that parses, over the plant's signals, read within the run."""
    from nlmpc_mj.requirements.signals import available, monitor_period
    from nlmpc_mj.requirements.stl import FormulaError, monitor
    from nlmpc_mj.requirements.verdict import PASS

    known = tuple(s.name for s in available(cfg.plant.type))
    for name, formula in cfg.requirements.items():
        key = f"requirements.{name}"
        if not _REQUIREMENT.fullmatch(name):
            raise origin.error(key, "a requirement's name must be letters, digits and '_', not starting with a digit")
        if name == PASS:
            raise origin.error(key, f"{PASS!r} is the name of a sweep's [pass] rule; choose another name")
        if not isinstance(formula, str) or not formula.strip():
            raise origin.error(key, f"expected an STL formula (a string), got {formula!r}")
        try:
            parsed = monitor(formula, known, monitor_period(cfg.controller.dt))
        except FormulaError as exc:
            problem = str(exc)
            if "unknown signal" in problem and cfg.plant.type != "mujoco":
                problem += " (u_achieved, w_achieved, tilt and wheel_slip need plant.type = 'mujoco')"
            raise origin.error(key, problem) from None
        if parsed.horizon > cfg.duration * (1 + 1e-9):
            raise origin.blame(
                {
                    key: f"reads the signals to t = {parsed.horizon:g} s, past the run's end "
                    f"(duration = {cfg.duration:g} s)",
                    "duration": f"must be >= {parsed.horizon:g} s, how far {key} reads the signals, "
                    f"got {cfg.duration:g}",
                }
            )


def _check_estimator(cfg: ExperimentConfig, origin: Origin) -> None:
    """Estimated parameters the model has, once each, with an estimator and a controller that adapts."""
    est = cfg.estimator
    for name in est.estimate:
        if name not in ESTIMATED_PARAMETERS:
            raise origin.error(
                "estimator.estimate", f"the model has no parameter {name!r}; valid: {', '.join(ESTIMATED_PARAMETERS)}"
            )
    if len(set(est.estimate)) != len(est.estimate):
        raise origin.error("estimator.estimate", f"lists a parameter twice: {list(est.estimate)}")
    if est.estimate and est.type == "none":
        raise origin.blame(
            {
                "estimator.estimate": "needs an estimator: estimator.type = 'ekf' or 'mhe'",
                "estimator.type": "'none' estimates nothing; use 'ekf' or 'mhe' with estimator.estimate",
            }
        )
    if est.estimate and cfg.controller.type != "nlmpc":
        raise origin.blame(
            {
                "estimator.estimate": "needs the NLMPC, whose prediction model uses the estimates, not "
                f"{cfg.controller.type}",
                "controller.type": f"{cfg.controller.type} cannot use estimated parameters; use nlmpc",
            }
        )


def _check_delay_compensation(cfg: ExperimentConfig, origin: Origin) -> None:
    ctrl = cfg.controller
    if ctrl.delay_compensation and ctrl.assumed_delay is None:
        raise origin.blame(
            {
                "controller.delay_compensation": "needs controller.assumed_delay, the delay to compensate, in [s]",
                "controller.assumed_delay": "is needed by delay_compensation = true; give the delay in [s]",
            }
        )
    if ctrl.assumed_delay is not None and ctrl.assumed_delay > 1.0:
        raise origin.error("controller.assumed_delay", f"must be <= 1 s, got {ctrl.assumed_delay}")


EARLY_CHECKS: tuple[Check, ...] = (
    _check_control_horizon,
    _check_sample_time,
    _check_position_box,
    _check_bounds_contain_zero,
    _check_feedback_law_reference,
    _check_duration,
    _check_plant_steps,
)
"""Cross-field checks before the robot limits resolve (they do not depend on them)."""
CHECKS: tuple[Check, ...] = (
    _check_accel_max,
    _check_weight_growth,
    _check_mismatch,
    _check_name,
    _check_reference,
    _check_estimator,
    _check_delay_compensation,
    _check_requirements,
)
"""Cross-field checks after the robot limits resolve."""


def run_checks(cfg: ExperimentConfig, origin: Origin, checks: Sequence[Check] = CHECKS) -> None:
    """The cross-field checks ``checks`` (by default those after the robot limits resolve), in order."""
    for check in checks:
        check(cfg, origin)
