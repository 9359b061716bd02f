"""Loading and validating experiment configs: the one place where untrusted input is checked.

Every problem raises :class:`~nlmpc_mj.errors.ConfigError` naming the file, the dotted key and
what would be valid.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, NoReturn, TypeVar

import numpy as np

from nlmpc_mj import robot
from nlmpc_mj.config.expression import ExpressionError, compile_expression
from nlmpc_mj.config.schema import (
    MPC_TYPES,
    REFERENCE_TYPES,
    ControllerConfig,
    ExperimentConfig,
    MismatchConfig,
    PlantConfig,
    ReferenceConfig,
)
from nlmpc_mj.errors import ConfigError

T = TypeVar("T")
Fail = Callable[[str], NoReturn]
"""Raises the ConfigError of one key with the problem given."""
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
MAX_PLANT_STEPS = 1e8
"""Largest number of plant steps a run may take."""


def read_toml(path: str | Path, text: str | None = None) -> dict[str, Any]:
    """A TOML file's tables, or ConfigError naming the file: missing, unreadable or not valid TOML.

    Args:
        path: The file (only named in errors when ``text`` is given).
        text: The file's contents, if already read.
    """
    source = str(path)
    if text is None:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(source, "", "file not found") from None
        except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
            raise ConfigError(source, "", f"cannot read: {exc.__class__.__name__}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "", f"not valid TOML: {exc}") from None


def load_config(path: str | Path, overrides: list[str] | None = None, text: str | None = None) -> ExperimentConfig:
    """Read a TOML experiment, apply ``--set`` overrides, validate, resolve defaults.

    Args:
        path: The TOML file (used as the name in errors when ``text`` is given).
        overrides: ``KEY=VALUE`` strings, dotted keys and TOML literal values.
        text: The file's contents, if already read (e.g. the embedded default).

    Returns:
        The validated config with every default resolved.
    """
    source = str(path)
    raw = read_toml(path, text)
    raw.setdefault("name", Path(source).stem)
    for item in overrides or []:
        apply_override(raw, item)
    return config_from_dict(raw, source)


def apply_override(raw: dict[str, Any], item: str) -> None:
    """Set a dotted key in a raw config dict from ``KEY=VALUE`` (VALUE is a TOML literal)."""
    key, sep, literal = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("--set", item, "expected KEY=VALUE, e.g. controller.dt=0.1")
    try:
        value = tomllib.loads(f"v = {literal.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        # A bare word is taken as a string, so that --set controller.solver=sqp works.
        value = literal.strip()
    node = raw
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError("--set", key, f"'{part}' is not a table")
        node = child
    node[parts[-1]] = value


def config_from_dict(raw: dict[str, Any], source: str) -> ExperimentConfig:
    """Build, resolve and cross-check an :class:`ExperimentConfig` from a parsed TOML dict.

    Defaults that depend on other keys are filled in before the dataclasses are built (they are
    required fields there); the cross-field checks then run on the built config, in this order.
    """
    raw = dict(raw)
    words: dict[str, str] = {}
    controller_raw = _table(raw.pop("controller", {}), "controller", source)
    controller = _values(ControllerConfig, controller_raw, "controller", source, words)
    plant_raw = _table(raw.pop("plant", {}), "plant", source)
    plant = _build(PlantConfig, plant_raw, "plant", source, **_default_timestep(plant_raw))
    controller.update(_controller_defaults(controller, plant, "qp_solver" in controller_raw))
    reference = _build_reference(_table(raw.pop("reference", {}), "reference", source), source)
    cfg = _build(
        ExperimentConfig, raw, "", source, controller=ControllerConfig(**controller), plant=plant, reference=reference
    )
    for check in CHECKS:
        check(cfg, source)
    _check_lateral_accel_needs_mpc(cfg, words, source)
    cfg = _resolve_robot_limits(cfg, words, source)
    for check in LATE_CHECKS:
        check(cfg, source)
    return cfg


def _default_timestep(plant_raw: dict[str, Any]) -> dict[str, Any]:
    """plant.timestep: 0.002 s (physics) for MuJoCo, 0.001 s for the kinematic plant."""
    if "timestep" in plant_raw:
        return {}
    return {"timestep": 0.002 if plant_raw.get("type") == "mujoco" else 0.001}


def _controller_defaults(given: dict[str, Any], plant: PlantConfig, qp_solver_given: bool) -> dict[str, Any]:
    """controller.dt (0.2 s for an MPC, the plant step for a feedback law), control_horizon (p), and
    qp_solver qrqp for the linearised MPC (its solver before it honoured qp_solver)."""
    kind = given.get("type", _default(ControllerConfig, "type"))
    defaults: dict[str, Any] = {}
    if "dt" not in given:
        defaults["dt"] = 0.2 if kind in MPC_TYPES else plant.timestep
    if "control_horizon" not in given:
        defaults["control_horizon"] = given.get("prediction_horizon", _default(ControllerConfig, "prediction_horizon"))
    if kind == "linearised" and not qp_solver_given:
        defaults["qp_solver"] = "qrqp"
    return defaults


def _default(cls: type, name: str) -> Any:
    return _fields(cls)[0][name].default


def _build_reference(raw: dict[str, Any], source: str) -> ReferenceConfig:
    ref_type = raw.get("type", "setpoint")
    if not isinstance(ref_type, str) or ref_type not in REFERENCE_TYPES:
        raise ConfigError(source, "reference.type", f"unknown type {ref_type!r}; valid: {', '.join(REFERENCE_TYPES)}")
    reference: ReferenceConfig = _build(REFERENCE_TYPES[ref_type], raw, "reference", source)
    return reference


def _table(value: Any, key: str, source: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(source, key, f"expected a table, got {type(value).__name__}")
    return value


def _build(cls: type[T], raw: dict[str, Any], prefix: str, source: str, **resolved: Any) -> T:
    """``cls`` from a table's keys, with the already built or resolved values ``resolved``."""
    return cls(**_values(cls, raw, prefix, source), **resolved)


def _values(
    cls: type, raw: dict[str, Any], prefix: str, source: str, words: dict[str, str] | None = None
) -> dict[str, Any]:
    """A table's values converted to the types of ``cls``; a ``words`` option goes into ``words`` instead."""
    fields, hints = _fields(cls)
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise ConfigError(source, key, f"unknown key; valid keys: {', '.join(sorted(fields))}")
    values = {}
    for name, value in raw.items():
        key = f"{prefix}.{name}" if prefix else name
        meta = fields[name].metadata
        converted = _convert(value, hints[name], meta, key, source)
        if words is not None and isinstance(converted, str) and converted in meta.get("words", ()):
            words[name] = converted
        else:
            values[name] = converted
    return values


@functools.cache
def _fields(cls: type) -> tuple[dict[str, dataclasses.Field[Any]], dict[str, Any]]:
    """A dataclass's fields, and the types a file may give for them: the type hint, or a field's ``words``
    besides (get_type_hints is slow: once per class)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    for name, f in fields.items():
        if "words" in f.metadata:
            hints[name] = hints[name] | Literal[tuple(f.metadata["words"])]
    return fields, hints


def _convert(value: Any, hint: Any, meta: Mapping[str, Any], key: str, source: str) -> Any:
    def fail(problem: str) -> NoReturn:
        raise ConfigError(source, key, problem)

    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        if len(members) == 1:
            return _convert(value, members[0], meta, key, source)
        problems = {}
        for member in members:
            try:
                return _convert(value, member, meta, key, source)
            except ConfigError as exc:
                problems[member] = exc.problem
        # Report the problem of the member the value looks like, and name the other forms.
        alike = [m for m in members if _same_kind(value, m)]
        if not alike:
            fail(f"expected {' or '.join(_describe(m) for m in members)}, got {value!r}")
        if typing.get_origin(alike[0]) is Literal:
            fail(f"{value!r} is not valid; valid: {' or '.join(_describe(m) for m in members)}")
        others = [_describe(m) for m in members if m is not alike[0]]
        fail(f"{problems[alike[0]]} (or {' or '.join(others)})")
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _build(hint, _table(value, key, source), key, source)
    if "matrix" in meta:
        return _matrix(value, int(meta["matrix"]), bool(meta.get("psd")), fail)
    if origin is Literal:
        if value not in args:
            fail(f"{value!r} is not valid; valid: {', '.join(map(str, args))}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            fail(f"expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(f"expected an integer, got {value!r}")
        _check_number(value, meta, fail)
        return value
    if hint is float:
        number = _number(value, fail)
        _check_number(number, meta, fail)
        return number
    if hint is str:
        if not isinstance(value, str):
            fail(f"expected a string, got {value!r}")
        if meta.get("expression"):
            try:
                compile_expression(value)
            except ExpressionError as exc:
                fail(str(exc))
        return value
    if origin is tuple:
        if not isinstance(value, list) or len(value) != len(args):
            fail(f"expected a list of {len(args)} numbers, got {value!r}")
        numbers = tuple(_number(v, fail) for v in value)
        for number in numbers:
            _check_number(number, meta, fail)
        if meta.get("interval") and not numbers[0] < numbers[1]:
            fail(f"lower bound must be below upper bound, got {list(numbers)}")
        return numbers
    raise TypeError(f"no converter for {hint}")  # pragma: no cover - a programming error


def _same_kind(value: Any, hint: Any) -> bool:
    """Whether a TOML value has the shape a type expects (a list for a tuple, a string for a Literal...)."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return all(isinstance(a, type(value)) for a in typing.get_args(hint))
    if origin is tuple:
        return isinstance(value, list)
    if hint in (int, float):
        return isinstance(value, int | float) and not isinstance(value, bool)
    if dataclasses.is_dataclass(hint):
        return isinstance(value, dict)
    return isinstance(hint, type) and isinstance(value, hint)


def _describe(hint: Any) -> str:
    """A type as a user writes it in TOML, for error messages."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return " or ".join(repr(a) for a in typing.get_args(hint))
    if origin is tuple:
        return f"a list of {len(typing.get_args(hint))} numbers"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(hint, "a table")


def _number(value: Any, fail: Fail) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(f"expected a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        fail(f"must be finite, got {value!r}")
    return number


def _check_number(value: float, meta: Mapping[str, Any], fail: Fail) -> None:
    if "bound" in meta and abs(value) > meta["bound"]:
        fail(f"must be within +-{meta['bound']}, got {value!r}")
    if meta.get("positive") and not value > 0:
        fail(f"must be > 0, got {value!r}")
    if "minimum" in meta and value < meta["minimum"]:
        fail(f"must be >= {meta['minimum']}, got {value!r}")


def _matrix(value: Any, n: int, psd: bool, fail: Fail) -> tuple[tuple[float, ...], ...]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        rows = np.eye(n) * _number(value, fail)
    elif isinstance(value, list) and len(value) == n and all(not isinstance(v, list) for v in value):
        rows = np.diag([_number(v, fail) for v in value])
    elif isinstance(value, list) and len(value) == n and all(isinstance(r, list) and len(r) == n for r in value):
        rows = np.array([[_number(v, fail) for v in r] for r in value])
    else:
        fail(f"expected a number, a list of {n} (diagonal) or {n} rows of {n}, got {value!r}")
    if psd:
        if not np.allclose(rows, rows.T):
            fail("must be symmetric")
        if np.linalg.eigvalsh(rows).min() < -1e-12:
            fail("must be positive semi-definite")
    return tuple(tuple(float(v) for v in r) for r in rows)


# Cross-field checks: each raises ConfigError naming the key to change, in the order of CHECKS, then the
# robot limits resolve, then LATE_CHECKS (the first problem found is the one reported).


def _check_control_horizon(cfg: ExperimentConfig, source: str) -> None:
    ctrl = cfg.controller
    if ctrl.control_horizon > ctrl.prediction_horizon:
        raise ConfigError(
            source,
            "controller.control_horizon",
            f"must be <= prediction_horizon ({ctrl.prediction_horizon}), got {ctrl.control_horizon}",
        )


def _check_sample_time(cfg: ExperimentConfig, source: str) -> None:
    """controller.dt is a whole number of plant steps."""
    dt, step = cfg.controller.dt, cfg.plant.timestep
    ratio = dt / step
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise ConfigError(source, "controller.dt", f"must be a whole multiple of plant.timestep ({step}), got {dt}")


def _check_position_box(cfg: ExperimentConfig, source: str) -> None:
    box = cfg.controller.position_box
    if box is not None and not (box[0] < box[1] and box[2] < box[3]):
        raise ConfigError(source, "controller.position_box", "expected [x_min, x_max, y_min, y_max], min < max")


def _check_bounds_contain_zero(cfg: ExperimentConfig, source: str) -> None:
    """An MPC must always be allowed to stop."""
    ctrl = cfg.controller
    for key, bounds in (("controller.u_bounds", ctrl.u_bounds), ("controller.w_bounds", ctrl.w_bounds)):
        if ctrl.is_mpc and not bounds[0] <= 0.0 <= bounds[1]:
            raise ConfigError(source, key, f"must contain 0 (stopping is always allowed), got {list(bounds)}")


def _check_feedback_law_reference(cfg: ExperimentConfig, source: str) -> None:
    """The feedback laws stabilise a setpoint; only the MPCs track."""
    ctrl = cfg.controller
    if not ctrl.is_mpc and cfg.reference.type != "setpoint":
        raise ConfigError(
            source, "controller.type", f"{ctrl.type} stabilises a setpoint only; use reference.type = 'setpoint'"
        )


def _check_duration(cfg: ExperimentConfig, source: str) -> None:
    """The run is a whole number of samples, at least one."""
    dt = cfg.controller.dt
    if cfg.duration < dt:
        raise ConfigError(source, "duration", f"must be at least one sample ({dt} s)")
    samples = cfg.duration / dt
    if abs(samples - round(samples)) > 1e-9 * samples:
        raise ConfigError(source, "duration", f"must be a whole number of samples of {dt} s, got {cfg.duration}")


def _check_plant_steps(cfg: ExperimentConfig, source: str) -> None:
    step = cfg.plant.timestep
    if cfg.duration / step > MAX_PLANT_STEPS:
        raise ConfigError(
            source, "plant.timestep", f"duration / timestep must be <= {MAX_PLANT_STEPS:.0e} steps, got {step}"
        )


def _check_lateral_accel_needs_mpc(cfg: ExperimentConfig, words: Mapping[str, str], source: str) -> None:
    ctrl = cfg.controller
    if (ctrl.lateral_accel_max is not None or "lateral_accel_max" in words) and not ctrl.is_mpc:
        raise ConfigError(
            source, "controller.lateral_accel_max", f"needs an MPC (nlmpc or linearised), not {ctrl.type}"
        )


def _resolve_robot_limits(cfg: ExperimentConfig, words: Mapping[str, str], source: str) -> ExperimentConfig:
    """du_max and lateral_accel_max given as "robot": the nominal robot's limits as numbers (at dt).

    They are the robot's, not the plant's: the same numbers on the kinematic and the MuJoCo plant, and
    whatever the mismatch, so that a controller config means the same controller on both.
    """
    if not words:
        return cfg
    ctrl = cfg.controller
    try:
        limits = robot.limits()
    except robot.RobotLimitsError as exc:
        key = f"controller.{next(iter(words))}"
        raise ConfigError(source, key, f"'robot' is not available: {exc}; give numbers") from None
    values: dict[str, Any] = {}
    if "du_max" in words:
        du_max = limits.du_max(ctrl.dt)
        if min(du_max) <= 0:
            raise ConfigError(
                source,
                "controller.du_max",
                f"'robot' allows no input change in a sample of {ctrl.dt} s (the wheels' velocity loop needs "
                f"{limits.settling_time:.3g} s to settle); use a "
                "longer dt or numbers",
            )
        values["du_max"] = du_max
    if "lateral_accel_max" in words:
        values["lateral_accel_max"] = limits.lateral_accel_max
    return dataclasses.replace(cfg, controller=dataclasses.replace(ctrl, **values))


def _check_weight_growth(cfg: ExperimentConfig, source: str) -> None:
    ctrl = cfg.controller
    if (ctrl.prediction_horizon - 1) * math.log10(ctrl.weight_growth) > 300:
        raise ConfigError(source, "controller.weight_growth", "weight_growth^(p-1) overflows; use a smaller value")


def _check_mismatch(cfg: ExperimentConfig, source: str) -> None:
    """Mismatch keys that need the physical plant, and delays that fit the sample time."""
    mis, dt = cfg.plant.mismatch, cfg.controller.dt
    if cfg.plant.type != "mujoco":
        nominal = MismatchConfig()
        for f in dataclasses.fields(mis):
            if f.metadata.get("mujoco") and getattr(mis, f.name) != getattr(nominal, f.name):
                raise ConfigError(source, f"plant.mismatch.{f.name}", "needs plant.type = 'mujoco'")
        if mis.push is not None:
            raise ConfigError(source, "plant.mismatch.push", "needs plant.type = 'mujoco'")
    if isinstance(mis.computation_delay, float) and mis.computation_delay > dt:
        raise ConfigError(
            source,
            "plant.mismatch.computation_delay",
            f"must be <= controller.dt ({dt} s), got {mis.computation_delay}",
        )
    for key in ("measurement_delay", "actuation_delay"):
        if getattr(mis, key) > 1.0:
            raise ConfigError(source, f"plant.mismatch.{key}", f"must be <= 1 s, got {getattr(mis, key)}")


def _check_name(cfg: ExperimentConfig, source: str) -> None:
    """The name becomes a directory name: no path separators, no leading dot."""
    if not _NAME.fullmatch(cfg.name):
        raise ConfigError(
            source, "name", f"must be letters, digits, '_', '-' or '.', not starting with '.', got {cfg.name!r}"
        )


def _check_reference(cfg: ExperimentConfig, source: str) -> None:
    """Velocity-reference expressions must be finite over the run and the horizon after it."""
    ref = cfg.reference
    if ref.type != "velocity":
        return
    t = np.linspace(0.0, cfg.duration + cfg.controller.prediction_horizon * cfg.controller.dt, 2001)
    for key in ("u_r", "w_r"):
        values = compile_expression(getattr(ref, key))(t)
        if not np.all(np.isfinite(values)):
            bad = t[~np.isfinite(values)][0]
            raise ConfigError(source, f"reference.{key}", f"is not finite at t = {bad:g} s")


CHECKS: tuple[Callable[[ExperimentConfig, str], None], ...] = (
    _check_control_horizon,
    _check_sample_time,
    _check_position_box,
    _check_bounds_contain_zero,
    _check_feedback_law_reference,
    _check_duration,
    _check_plant_steps,
)
"""Cross-field checks before the robot limits resolve (with lateral_accel_max's, which needs the words)."""
LATE_CHECKS: tuple[Callable[[ExperimentConfig, str], None], ...] = (
    _check_weight_growth,
    _check_mismatch,
    _check_name,
    _check_reference,
)
"""Cross-field checks after the robot limits resolve."""


def config_to_dict(cfg: Any) -> Any:
    """The resolved config as plain JSON/TOML-able data (lists, not tuples)."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: config_to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple):
        return [config_to_dict(v) for v in cfg]
    return cfg
