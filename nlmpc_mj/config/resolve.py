"""Resolving a config: the controller's and the estimator's options classes, the defaults that follow from other
keys, the robot's words and paths, the plug-in's params; then the cross-field checks.

Shared by the loader (:mod:`nlmpc_mj.config.load`) and variants (:mod:`nlmpc_mj.config.variants`), so that a
variant of a config is exactly the config a file with its values would load as.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from nlmpc_mj import robot
from nlmpc_mj.config.checks import EARLY_CHECKS, run_checks
from nlmpc_mj.config.convert import convert, fields
from nlmpc_mj.config.options import (
    MPC_TYPES,
    OPTION_CLASSES,
    ControllerConfig,
    ControllerOptions,
    FeedbackLawOptions,
    MpcOptions,
    PluginConfig,
)
from nlmpc_mj.config.origin import Origin
from nlmpc_mj.config.plugins import check_params
from nlmpc_mj.config.schema import ESTIMATOR_CLASSES, EstimatorConfig, ExperimentConfig, PlantConfig
from nlmpc_mj.errors import ConfigError
from nlmpc_mj.registry import PluginError, is_plugin

DEFAULT_DT = 0.2
"""controller.dt in [s] of every controller but the feedback laws (which sample at the plant's step)."""
DEFAULT_TIMESTEP = 0.001
"""plant.timestep in [s] of either plant; the robots' MJCF <option timestep> is the same (a test checks it)."""
RENAMED_KEYS = {
    "samson_k1": ("k1", "samson"),
    "samson_k2": ("k2", "samson"),
    "astolfi_k": ("k", "astolfi"),
    "astolfi_p2": ("p2", "astolfi"),
    "astolfi_p3": ("p3", "astolfi"),
}
"""[controller] keys of older files and their names now (Samson's and Astolfi's gains, in their own classes)."""


def controller_class(name: Any, source: str) -> type[ControllerOptions]:
    """The options class of ``controller.type`` (a registered name, or module:attr: :class:`PluginConfig`).

    Raises:
        ConfigError: ``name`` is not a string, or not registered.
    """
    from nlmpc_mj.controllers import CONTROLLERS

    if not isinstance(name, str):
        raise ConfigError(source, "controller.type", f"expected a string, got {name!r}; valid: {CONTROLLERS.valid()}")
    if is_plugin(name):
        return PluginConfig
    try:
        entry = CONTROLLERS.entry(name)
    except PluginError as exc:
        raise ConfigError(source, "controller.type", str(exc)) from None
    return entry.config_class or PluginConfig


def convert_controller(raw: Mapping[str, Any], source: str) -> tuple[dict[str, Any], dict[str, str]]:
    """[controller]'s values converted, each by the options class of the type given (or, for a key of another
    controller, by that controller's class: a bad value is an error even where the key is dropped), and
    the words given (``du_max = "robot"``) apart.

    Raises:
        ConfigError: a key of no controller, or a bad value.
    """
    cls = controller_class(raw.get("type", "nlmpc"), source)
    own, _ = fields(cls)
    values: dict[str, Any] = {}
    words: dict[str, str] = {}
    for name, value in raw.items():
        owner = cls if name in own else next((c for c in OPTION_CLASSES if name in fields(c)[0]), None)
        if owner is None:
            new_name, law = RENAMED_KEYS.get(name, ("", ""))
            renamed = f"now {new_name!r} with type = {law!r}; " if new_name else ""
            raise ConfigError(
                source, f"controller.{name}", f"unknown key; {renamed}valid keys: {', '.join(sorted(own))}"
            )
        known, hints = fields(owner)
        meta = known[name].metadata
        converted = convert(value, hints[name], meta, f"controller.{name}", source)
        if isinstance(converted, str) and converted in meta.get("words", ()):
            words[name] = converted
        else:
            values[name] = converted
    return values, words


def controller_options(
    given: Mapping[str, Any], words: Mapping[str, str], droppable: set[str], plant: PlantConfig, origin: Origin
) -> tuple[ControllerOptions, dict[str, str]]:
    """The controller's options from the values given, with the defaults that follow from other keys.

    Args:
        given: Converted values by field name (words apart), including ``type`` if given.
        words: Words given, by field name.
        droppable: Keys given by an earlier layer than the type (the file's, when a --set or a variant
            switches the type): dropped where the new type has no such key, unless the key ``binds``.
        plant: The resolved plant (the feedback laws' dt is its step).
        origin: Where the values came from.

    Returns:
        The options, and the words to resolve (the dynamic model's accel_max = "robot" by default).
    """
    name = given.get("type", "nlmpc")
    cls = controller_class(name, origin.source)
    own, _ = fields(cls)
    for key, value in [*given.items(), *words.items()]:
        if key not in own:
            _check_dropped(key, value, name, key in droppable, origin)
    values = {k: v for k, v in given.items() if k in own}
    words = {k: w for k, w in words.items() if k in own}
    if "dt" not in values:
        feedback = issubclass(cls, FeedbackLawOptions)
        values["dt"] = plant.timestep if feedback else DEFAULT_DT
        if feedback:
            origin.derived["controller.dt"] = "plant.timestep"
    if issubclass(cls, MpcOptions) and "control_horizon" not in values:
        values["control_horizon"] = values.get("prediction_horizon", own["prediction_horizon"].default)
        origin.derived["controller.control_horizon"] = "controller.prediction_horizon"
    controller = cls(**values)
    if isinstance(controller, ControllerConfig):
        _check_model(controller, words, origin)
        if controller.model == "dynamic" and controller.accel_max is None and "accel_max" not in words:
            words["accel_max"] = "robot"
    return controller, words


def _check_dropped(key: str, value: Any, name: str, droppable: bool, origin: Origin) -> None:
    """A key given that the controller ``name`` has not: the file's key of the controller a --set replaced is
    dropped (unless it binds and is not its default); otherwise it is the error of a key or of the type."""
    if key == "params":
        if value:
            raise origin.error(
                "controller.params",
                f"is for plug-ins; {name} takes its settings as keys of [controller] (docs/config.md)",
            )
        return
    owners = [c for c in OPTION_CLASSES if key in fields(c)[0]]
    meta = fields(owners[0])[0][key]
    if droppable and not (meta.metadata.get("binds") and value != meta.default):
        return
    names = _owners(key)
    given = f"{value!r} " if isinstance(value, str) else ""  # a word or an option says which one
    raise origin.blame(
        {
            f"controller.{key}": f"{given}needs controller.type = {names}, not {name!r}",
            "controller.type": f"{name} cannot impose controller.{key} (a key of {names}); use one of them, "
            f"or remove {key}",
        }
    )


def _owners(key: str) -> str:
    """The controllers that have ``key``, in words."""
    from nlmpc_mj.controllers import CONTROLLERS

    shipped = [n for n in CONTROLLERS.shipped() if key in fields(CONTROLLERS.entry(n).config_class or PluginConfig)[0]]
    words = " or ".join(repr(n) for n in shipped)
    if set(MPC_TYPES) <= set(shipped):
        words = f"an MPC ({words})"
    if key in fields(PluginConfig)[0]:
        words += " or a plug-in (module:attr)"
    return words


def _check_model(ctrl: ControllerConfig, words: Mapping[str, str], origin: Origin) -> None:
    """accel_max bounds the dynamic model's accelerations."""
    if ctrl.model != "dynamic" and (ctrl.accel_max is not None or "accel_max" in words):
        raise origin.blame(
            {
                "controller.accel_max": "bounds the dynamic model's accelerations: needs controller.model = "
                "'dynamic' (the kinematic model's rate bound is du_max)",
                "controller.model": f"{ctrl.model!r} has no acceleration inputs for controller.accel_max; use "
                "'dynamic', or remove accel_max",
            }
        )


def estimator_class(name: Any, source: str) -> type[EstimatorConfig]:
    """The options class of ``estimator.type``, as its registry entry names it.

    Raises:
        ConfigError: ``name`` is not a string, or not registered.
    """
    from nlmpc_mj.estimation.filters import ESTIMATORS

    if not isinstance(name, str):
        raise ConfigError(source, "estimator.type", f"expected a string, got {name!r}; valid: {ESTIMATORS.valid()}")
    try:
        entry = ESTIMATORS.entry(name)
    except PluginError as exc:
        raise ConfigError(source, "estimator.type", str(exc)) from None
    return entry.config_class or EstimatorConfig


def convert_estimator(raw: Mapping[str, Any], source: str) -> dict[str, Any]:
    """[estimator]'s values converted, each by the options class of the type given (or, for a key of another
    estimator, by that estimator's class: a bad value is an error even where the key is dropped).

    Raises:
        ConfigError: an unknown type, a key of no estimator, or a bad value.
    """
    cls = estimator_class(raw.get("type", "none"), source)
    own, _ = fields(cls)
    values: dict[str, Any] = {}
    for name, value in raw.items():
        owner = cls if name in own else next((c for c in ESTIMATOR_CLASSES if name in fields(c)[0]), None)
        if owner is None:
            raise ConfigError(source, f"estimator.{name}", f"unknown key; valid keys: {', '.join(sorted(own))}")
        known, hints = fields(owner)
        values[name] = convert(value, hints[name], known[name].metadata, f"estimator.{name}", source)
    return values


def estimator_options(given: Mapping[str, Any], droppable: set[str], origin: Origin) -> EstimatorConfig:
    """The estimator's options from the values given (converted, :func:`convert_estimator`).

    Args:
        given: Values by field name, including ``type`` if given.
        droppable: Keys given by an earlier layer than the type (the file's, when a --set or a variant
            switches the type): dropped where the new type has no such key.
        origin: Where the values came from.

    Raises:
        ConfigError: a key of another estimator given with this type (``horizon`` with ekf), from the side of
            the key the user set last.
    """
    name = given.get("type", "none")
    cls = estimator_class(name, origin.source)
    own, _ = fields(cls)
    for key in given:
        if key not in own and key not in droppable:
            owners = " or ".join(repr(c.type) for c in ESTIMATOR_CLASSES if key in fields(c)[0])
            valid = ", ".join(sorted(own))
            raise origin.blame(
                {
                    f"estimator.{key}": f"needs estimator.type = {owners}, not {name!r}; valid keys: {valid}",
                    "estimator.type": f"{name} has no estimator.{key} (a key of {owners}); use it, or remove {key}",
                }
            )
    return cls(**{k: v for k, v in given.items() if k in own})


def default_timestep(plant_raw: Mapping[str, Any]) -> dict[str, Any]:
    """plant.timestep: 0.001 s for either plant (for MuJoCo the step docs/mujoco_plant.md#time-step justifies)."""
    if "timestep" in plant_raw:
        return {}
    return {"timestep": DEFAULT_TIMESTEP}


def check_plant_type(name: Any, source: str) -> None:
    """plant.type is a registered name."""
    from nlmpc_mj.plants import PLANTS

    if not isinstance(name, str):
        raise ConfigError(source, "plant.type", f"expected a string, got {name!r}; valid: {', '.join(PLANTS.names())}")
    if name not in PLANTS.names():
        raise ConfigError(source, "plant.type", f"unknown type {name!r}; valid: {', '.join(PLANTS.names())}")


def resolve_robot(plant: PlantConfig, origin: Origin) -> PlantConfig:
    """plant.robot: a shipped robot's name stays a name; a path becomes absolute (relative to the config file's
    folder, or to the working folder for a --set override or a variant). Either must describe: a known name, a
    file that exists, compiles and follows the naming convention (mjcf/README.md)."""
    name = plant.robot
    if robot.is_path(name):
        folder = Path.cwd() if origin.setter_for("plant.robot") else Path(origin.source).parent
        try:
            name = str(robot.robot_file(name, folder))
        except robot.RobotError as exc:
            raise origin.error("plant.robot", str(exc)) from None
    try:
        robot.describe(name)
    except robot.RobotError as exc:
        raise origin.error("plant.robot", str(exc)) from None
    return dataclasses.replace(plant, robot=name)


def finish(cfg: ExperimentConfig, words: Mapping[str, str], origin: Origin) -> ExperimentConfig:
    """The cross-field checks, with the robot's words resolved between the early and the other checks, the
    plug-in's folders and params resolved, and the provenance kept on the config."""
    run_checks(cfg, origin, EARLY_CHECKS)
    cfg = _resolve_robot_limits(cfg, words, origin)
    run_checks(cfg, origin)
    cfg = _resolve_plugin(cfg, origin)
    kept = {f"controller.{k}": w for k, w in words.items() if f"controller.{k}" in origin.given}
    return dataclasses.replace(cfg, provenance=origin.provenance(kept))


def _resolve_robot_limits(cfg: ExperimentConfig, words: Mapping[str, str], origin: Origin) -> ExperimentConfig:
    """du_max, lateral_accel_max and accel_max given as "robot": the nominal limits of plant.robot as numbers
    (at dt).

    They are the robot's, not the plant's: the same numbers on the kinematic and the MuJoCo plant, and
    whatever the mismatch, so that a controller config means the same controller on both.
    """
    if not words:
        return cfg
    ctrl = cfg.controller
    limits = robot.limits(cfg.plant.robot)  # plant.robot describes (resolve_robot)
    values: dict[str, Any] = {}
    if "du_max" in words:
        du_max = limits.du_max(ctrl.dt)
        if min(du_max) <= 0:
            settle = f"the wheels' velocity loop needs {limits.settling_time:.3g} s to settle"
            raise origin.blame(
                {
                    "controller.du_max": f"'robot' allows no input change in a sample of {ctrl.dt} s ({settle}); "
                    "use a longer dt or numbers",
                    "controller.dt": f"must be longer for du_max = 'robot': it allows no input change in a sample "
                    f"of {ctrl.dt} s ({settle}); got {ctrl.dt}",
                }
            )
        values["du_max"] = du_max
    if "lateral_accel_max" in words:
        values["lateral_accel_max"] = limits.lateral_accel_max
    if "accel_max" in words:  # the dynamic model: the per-sample rate bound as a mean acceleration over dt
        values["accel_max"] = tuple(v / ctrl.dt for v in limits.du_max(ctrl.dt))
    return dataclasses.replace(cfg, controller=dataclasses.replace(ctrl, **values))


def _resolve_plugin(cfg: ExperimentConfig, origin: Origin) -> ExperimentConfig:
    """A controller nlmpc-mj does not ship: controller.plugin_path made absolute (from the config file's folder,
    or the working folder for a --set or a variant), then the config file's folder and the working folder; the
    plug-in imported (not built: the run builds it) and its params checked against what it declares."""
    from nlmpc_mj.controllers import CONTROLLERS

    ctrl = cfg.controller
    if not isinstance(ctrl, PluginConfig):
        return cfg
    folder = Path(origin.source).resolve().parent
    given_here = Path.cwd() if origin.setter_for("controller.plugin_path") else folder
    dirs = [str((given_here / d).resolve()) for d in ctrl.plugin_path]
    if folder.is_dir():
        dirs.append(str(folder))
    dirs.append(os.getcwd())
    search = tuple(dict.fromkeys(dirs))
    try:
        factory = CONTROLLERS.target(ctrl.type, search)
    except PluginError as exc:
        raise origin.error("controller.type", str(exc)) from None
    try:
        params = check_params(factory, ctrl.params, ctrl.type, origin.source)
    except ConfigError as exc:
        raise origin.attribute(exc) from None
    return dataclasses.replace(cfg, controller=dataclasses.replace(ctrl, plugin_path=search, params=params))


__all__ = [
    "DEFAULT_DT",
    "DEFAULT_TIMESTEP",
    "check_plant_type",
    "controller_class",
    "controller_options",
    "convert_controller",
    "convert_estimator",
    "default_timestep",
    "estimator_class",
    "estimator_options",
    "finish",
    "resolve_robot",
]
