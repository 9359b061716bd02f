"""Loading experiment configs: the one place where untrusted input is checked.

The jobs are in their own modules: reading TOML and finding experiments (:mod:`~nlmpc_mj.config.toml`),
``--set`` overrides (:mod:`~nlmpc_mj.config.overrides`), where each value came from
(:mod:`~nlmpc_mj.config.origin`), the converter (:mod:`~nlmpc_mj.config.convert`), the defaults that follow
from other keys (:mod:`~nlmpc_mj.config.resolve`), the cross-field checks (:mod:`~nlmpc_mj.config.checks`) and
plug-in params (:mod:`~nlmpc_mj.config.plugins`). This module joins them: :func:`load_config`. Every problem
raises :class:`~nlmpc_mj.errors.ConfigError` naming the file (or the ``--set``), the dotted key and what would
be valid. The loader builds no controller: the run does, once (:func:`nlmpc_mj.controllers.make_controller`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from nlmpc_mj.config.convert import build, fields, table
from nlmpc_mj.config.origin import Origin
from nlmpc_mj.config.overrides import apply_override
from nlmpc_mj.config.resolve import (
    check_plant_type,
    controller_options,
    convert_controller,
    convert_estimator,
    default_timestep,
    estimator_options,
    finish,
    resolve_robot,
)
from nlmpc_mj.config.schema import REFERENCE_TYPES, ExperimentConfig, PlantConfig, ReferenceConfig
from nlmpc_mj.config.toml import find_experiment, read_toml
from nlmpc_mj.errors import ConfigError

__all__ = [
    "apply_override",
    "config_from_dict",
    "config_to_dict",
    "find_experiment",
    "load_config",
    "read_toml",
]


def load_config(path: str | Path, overrides: list[str] | None = None, text: str | None = None) -> ExperimentConfig:
    """Read a TOML experiment, apply ``--set`` overrides, validate, resolve defaults.

    Args:
        path: The TOML file, or a shipped experiment's name as ``nlmpc-mj run`` takes it
            (``paper/fig07_exponential``, or its stem ``fig07_exponential`` where that is unique; see
            ``nlmpc-mj list``). With ``text``, only the name used in errors.
        overrides: ``KEY=VALUE`` strings, dotted keys and TOML literal values. An error in a value they
            set names the override (``--set KEY=VALUE: problem``), not the file.
        text: The file's contents, if already read (e.g. the embedded default).

    Returns:
        The validated config with every default resolved.

    Raises:
        ConfigError: The file or name is not found (with the close experiment names), or a key or value
            is wrong.
    """
    if text is None:
        path = find_experiment(str(path))
    source = str(path)
    raw = read_toml(path, text)
    raw.setdefault("name", Path(source).stem)
    for item in overrides or []:
        apply_override(raw, item)
    return config_from_dict(raw, source, overrides)


def config_from_dict(raw: dict[str, Any], source: str, overrides: list[str] | None = None) -> ExperimentConfig:
    """Build, resolve and cross-check an :class:`ExperimentConfig` from a parsed TOML dict.

    Defaults that depend on other keys are filled in before the dataclasses are built (they are
    required fields there); the cross-field checks then run on the built config.

    Args:
        raw: The parsed file, with any overrides already applied (:func:`apply_override`).
        source: The file, named in errors about its values.
        overrides: The overrides applied to ``raw``: errors about the values they set name them instead.
    """
    origin = Origin.of_file(source, raw, overrides)
    try:
        return _build_config(raw, origin)
    except ConfigError as exc:
        raise origin.attribute(exc) from None


def _build_config(raw: dict[str, Any], origin: Origin) -> ExperimentConfig:
    source = origin.source
    raw = dict(raw)
    for key in [f.name for f in dataclasses.fields(ExperimentConfig) if f.metadata.get("internal")]:
        if key in raw:  # not a key of the file, though a field
            valid = ", ".join(sorted(fields(ExperimentConfig)[0]))
            raise ConfigError(source, key, f"unknown key; valid keys: {valid}")
    controller_raw = table(raw.pop("controller", {}), "controller", source)
    given, words = convert_controller(controller_raw, source)
    plant_raw = table(raw.pop("plant", {}), "plant", source)
    check_plant_type(plant_raw.get("type", "kinematic"), source)
    plant = build(PlantConfig, plant_raw, "plant", source, **default_timestep(plant_raw))
    plant = resolve_robot(plant, origin)
    # The file's keys of a controller that a --set replaced (by its type) are dropped where the new one has none.
    switched = origin.setter_for("controller.type") is not None
    droppable = {k for k in [*given, *words] if switched and origin.setter_for(f"controller.{k}") is None}
    controller, words = controller_options(given, words, droppable, plant, origin)
    reference = _build_reference(table(raw.pop("reference", {}), "reference", source), origin)
    estimator_given = convert_estimator(table(raw.pop("estimator", {}), "estimator", source), source)
    switched = origin.setter_for("estimator.type") is not None
    droppable = {k for k in estimator_given if switched and origin.setter_for(f"estimator.{k}") is None}
    estimator = estimator_options(estimator_given, droppable, origin)
    cfg = build(
        ExperimentConfig, raw, "", source, controller=controller, plant=plant, reference=reference, estimator=estimator
    )
    return finish(cfg, words, origin)


def _build_reference(raw: dict[str, Any], origin: Origin) -> ReferenceConfig:
    source = origin.source
    ref_type = raw.get("type", "setpoint")
    if not isinstance(ref_type, str) or ref_type not in REFERENCE_TYPES:
        raise ConfigError(source, "reference.type", f"unknown type {ref_type!r}; valid: {', '.join(REFERENCE_TYPES)}")
    cls = REFERENCE_TYPES[ref_type]
    unknown = sorted(set(raw) - set(fields(cls)[0]))
    item = origin.override_for("reference.type")
    if unknown and item is not None and origin.override_for(f"reference.{unknown[0]}") is None:
        # The file's keys of another type of reference: the override of the type is what made them wrong.
        raise ConfigError(
            "--set",
            "reference.type",
            f"the file's reference.{unknown[0]} is not a key of a {ref_type} reference (valid keys: "
            f"{', '.join(sorted(fields(cls)[0]))}); set the whole table, e.g. "
            f"--set 'reference={{type=\"{ref_type}\"}}'",
            override=item,
        )
    reference: ReferenceConfig = build(cls, raw, "reference", source)
    return reference


def config_to_dict(cfg: Any) -> Any:
    """The resolved config as plain JSON/TOML-able data (lists, not tuples)."""
    if dataclasses.is_dataclass(cfg):
        return {
            f.name: config_to_dict(getattr(cfg, f.name))
            for f in dataclasses.fields(cfg)
            if not f.metadata.get("internal")
        }
    if isinstance(cfg, Mapping):
        return {k: config_to_dict(v) for k, v in cfg.items()}
    if isinstance(cfg, tuple):
        return [config_to_dict(v) for v in cfg]
    return cfg
