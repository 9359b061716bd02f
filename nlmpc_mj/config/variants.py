"""Variants of a loaded config: typed copies with some values changed, checked as the loader checks a file.

:func:`with_values` is what a sweep trial, a margin evaluation or an environment's reset uses instead of
writing ``KEY=VALUE`` strings and loading the file again: each value goes through the loader's converter
(the same errors), is applied with :func:`dataclasses.replace`, the defaults that follow from other keys
and the robot's words are resolved again, and only the cross-field checks run again.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any

from nlmpc_mj.config.convert import build, convert, fields, table
from nlmpc_mj.config.load import config_to_dict
from nlmpc_mj.config.options import Params, thaw
from nlmpc_mj.config.origin import Origin, Setter, dotted_keys
from nlmpc_mj.config.overrides import set_dotted
from nlmpc_mj.config.resolve import (
    check_plant_type,
    controller_options,
    convert_controller,
    convert_estimator,
    estimator_options,
    finish,
    resolve_robot,
)
from nlmpc_mj.config.schema import REFERENCE_TYPES, ExperimentConfig
from nlmpc_mj.errors import ConfigError

__all__ = ["with_values"]

_TABLES = ("controller", "plant", "reference", "estimator")


def with_values(config: ExperimentConfig, values: Mapping[str, Any], source: str = "with_values") -> ExperimentConfig:
    """``config`` with ``values`` set, as if its file gave them (they win over the file's).

    Args:
        config: A loaded config (:func:`~nlmpc_mj.config.load.load_config`, or a variant of one).
        values: Dotted keys and TOML-like values (numbers, strings, booleans, lists, tables as dicts), e.g.
            ``{"plant.mismatch.track_width_scale": 1.1, "seed": 3, "controller.type": "samson"}``. A table
            value replaces the table, as ``--set`` does (``{"plant.mismatch": {...}}``: the keys it does not give
            are nominal again); a dotted key sets one member. A
            ``controller.type`` switches the controller's options class: the keys the config was given that the
            new type has are kept, the others dropped (unless they bind, e.g. a lateral_accel_max on a
            feedback law), and its defaults follow again (a feedback law's dt is the plant's step). An
            ``estimator.type`` switches the estimator's options class in the same way (an MHE's horizon is
            dropped for the EKF).
        source: Named in errors about these values, e.g. ``"sweep.toml: controllers.samson"``.

    A new ``reference.type`` is a new reference of the values given for it (the old one's keys are not
    carried). A config built in Python (not loaded) keeps all its values, as if its file gave them all.

    Returns:
        The new config (``config`` is not changed). Words such as ``du_max = "robot"`` are resolved again
        (a new ``controller.dt`` gives a new rate bound).

    Raises:
        ConfigError: a key or a value is wrong, or the new config fails a cross-field check; against
            ``source`` for a problem with these values, else against what gave the key before.
    """
    prov = config.provenance
    if not prov.given:  # built in Python, not loaded: every value it holds was chosen
        prov = dataclasses.replace(prov, given=frozenset(dotted_keys(config_to_dict(config))))
        config = dataclasses.replace(config, provenance=prov)
    layer = max((setter.layer for setter in prov.setters), default=0) + 1
    setters = [Setter(key, source, None, layer) for key in values]
    given = set(prov.given)
    for key in values:
        parts = key.split(".")
        given.update(".".join(parts[: i + 1]) for i in range(len(parts)))
        if isinstance(values[key], Mapping):
            given.update(f"{key}.{member}" for member in dotted_keys(values[key]))
    origin = Origin(dataclasses.replace(prov, given=frozenset(given), setters=(*prov.setters, *setters)))
    try:
        return _apply(config, values, origin)
    except ConfigError as exc:
        raise origin.attribute(exc) from None


def _apply(config: ExperimentConfig, values: Mapping[str, Any], origin: Origin) -> ExperimentConfig:
    source = origin.source
    tree: dict[str, Any] = {}
    for key, value in values.items():
        set_dotted(tree, key, thaw(value))
    changes: dict[str, Any] = {}
    top_fields, top_hints = fields(ExperimentConfig)
    for key, value in tree.items():
        if key in _TABLES:
            continue
        if key not in top_fields:
            raise ConfigError(source, key, f"unknown key; valid keys: {', '.join(sorted(top_fields))}")
        changes[key] = convert(value, top_hints[key], top_fields[key].metadata, key, source)
    plant = config.plant
    if "plant" in tree:
        plant_tree = table(tree["plant"], "plant", source)
        if "type" in plant_tree:
            check_plant_type(plant_tree["type"], source)
        plant = _replaced(plant, plant_tree, "plant", source, _whole(values))
        if "robot" in plant_tree:
            plant = resolve_robot(plant, origin)
    if "estimator" in tree:
        changes["estimator"] = _estimator(config, tree["estimator"], origin)
    if "reference" in tree:
        whole = "reference" in _whole(values)
        changes["reference"] = _reference(config, table(tree["reference"], "reference", source), source, whole)
    controller, words = _controller(config, tree.get("controller", {}), plant, values, origin)
    cfg = dataclasses.replace(config, **changes, plant=plant, controller=controller)
    return finish(cfg, words, origin)


def _controller(
    config: ExperimentConfig, new: Any, plant: Any, values: Mapping[str, Any], origin: Origin
) -> tuple[Any, dict[str, str]]:
    """The controller's options: the keys given before (words as words), the new ones over them."""
    source = origin.source
    new = table(new, "controller", source)
    old = config.controller
    prov = config.provenance
    old_words = {k.split(".", 1)[1]: w for k, w in prov.words}
    kept = {
        f.name: getattr(old, f.name)
        for f in dataclasses.fields(old)
        if f"controller.{f.name}" in prov.given and f.name not in old_words
    }
    kept["type"] = new.get("type", old.type)
    raw = {**new}
    if isinstance(new.get("params"), Mapping) and any(k.startswith("controller.params.") for k in values):
        raw["params"] = {**dict(getattr(old, "params", Params())), **new["params"]}  # members set, not the table
    converted, words = convert_controller({"type": kept["type"], **raw}, source)
    switched = converted["type"] != old.type
    merged = {**kept, **converted}
    words = {**{k: w for k, w in old_words.items() if k not in converted}, **words}
    droppable = {k for k in [*kept, *old_words] if switched and k not in raw}
    return controller_options(merged, words, droppable, plant, origin)


def _estimator(config: ExperimentConfig, new: Any, origin: Origin) -> Any:
    """The estimator's options: the keys given before, the new ones over them; a new type switches the options
    class, keeping the keys given before that it has and dropping the others."""
    new = table(new, "estimator", origin.source)
    old = config.estimator
    given = config.provenance.given
    kept = {f.name: getattr(old, f.name) for f in dataclasses.fields(old) if f"estimator.{f.name}" in given}
    kept["type"] = new.get("type", old.type)
    converted = convert_estimator({"type": kept["type"], **new}, origin.source)
    switched = converted["type"] != old.type
    droppable = {k for k in kept if switched and k not in new}
    return estimator_options({**kept, **converted}, droppable, origin)


def _whole(values: Mapping[str, Any]) -> frozenset[str]:
    """The keys ``values`` gives a whole table for (``"plant.mismatch": {...}``): replaced, as ``--set`` does."""
    return frozenset(k for k, v in values.items() if isinstance(v, Mapping))


def _replaced(obj: Any, tree: Mapping[str, Any], prefix: str, source: str, whole: frozenset[str] = frozenset()) -> Any:
    """``obj`` (a dataclass) with the tree's values converted and set: a nested table member by member where
    dotted keys set its members, built anew from its defaults where ``whole`` names it (a table value)."""
    known, hints = fields(type(obj))
    changes = {}
    for key, value in tree.items():
        where = f"{prefix}.{key}"
        if key not in known:
            raise ConfigError(source, where, f"unknown key; valid keys: {', '.join(sorted(known))}")
        current = getattr(obj, key)
        nested = _dataclass_of(hints[key])
        if nested is not None and isinstance(value, dict) and dataclasses.is_dataclass(current) and where not in whole:
            changes[key] = _replaced(current, value, where, source, whole)
        elif nested is not None and isinstance(value, dict):
            changes[key] = build(nested, value, where, source)
        else:
            changes[key] = convert(value, hints[key], known[key].metadata, where, source)
    return dataclasses.replace(obj, **changes)


def _reference(config: ExperimentConfig, tree: Mapping[str, Any], source: str, whole: bool = False) -> Any:
    """The reference with the tree's values; a new type, or the whole table given, is a new reference of the
    keys given for it."""
    old = config.reference
    kind = tree.get("type", old.type)
    if kind == old.type and not whole:
        return _replaced(old, tree, "reference", source)
    if not isinstance(kind, str) or kind not in REFERENCE_TYPES:
        raise ConfigError(source, "reference.type", f"unknown type {kind!r}; valid: {', '.join(REFERENCE_TYPES)}")
    return build(REFERENCE_TYPES[kind], dict(tree), "reference", source)


def _dataclass_of(hint: Any) -> type | None:
    """The dataclass a field's type holds (``X`` or ``X | None``), if any."""
    for member in (hint, *typing.get_args(hint)):
        if isinstance(member, type) and dataclasses.is_dataclass(member):
            return member
    return None
