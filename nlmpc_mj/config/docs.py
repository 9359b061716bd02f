"""docs/config.md: every key of an experiment config, rendered as Markdown from the schema.

The schema's frozen dataclasses (:mod:`nlmpc_mj.config.schema`, the controllers' in
:mod:`nlmpc_mj.config.options`) document each field in its ``metadata["doc"]``; this module walks
:func:`dataclasses.fields` from :class:`~nlmpc_mj.config.schema.ExperimentConfig` and prints one table per
TOML table, with each key's dotted name, type, default, constraints and documentation: ``[controller]`` once
per registered controller (its entry's options class), ``[estimator]`` once per estimator, and the
``[controller.params]`` of every installed controller nlmpc-mj does not ship (and of ``--plugin module:attr``).
``docs/config.md`` is its output with nothing installed, and a test checks that it is current, so the page
cannot drift from the code.

Regenerate it with::

    python -m nlmpc_mj.config.docs --out docs/config.md
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import types
import typing
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, Union

from nlmpc_mj.config.options import (
    AstolfiConfig,
    ControllerConfig,
    ControllerOptions,
    FeedbackLawOptions,
    LinearisedConfig,
    MpcOptions,
    PluginConfig,
    SamsonConfig,
)
from nlmpc_mj.config.schema import EkfConfig, EstimatorConfig, ExperimentConfig, MheConfig

CONTROLLER_SECTIONS: tuple[tuple[str, type, type | None], ...] = (
    ("[controller]", ControllerOptions, None),
    ('[controller] with type = "nlmpc", "linearised" or a plug-in', MpcOptions, ControllerOptions),
    ('[controller] with type = "nlmpc"', ControllerConfig, MpcOptions),
    ('[controller] with type = "linearised"', LinearisedConfig, MpcOptions),
    ('[controller] with type = "samson" or "astolfi"', FeedbackLawOptions, ControllerOptions),
    ('[controller] with type = "samson"', SamsonConfig, FeedbackLawOptions),
    ('[controller] with type = "astolfi"', AstolfiConfig, FeedbackLawOptions),
    ("[controller] with a plug-in type (module:attr, or an installed package's name)", PluginConfig, MpcOptions),
)
"""The controllers' options, each with the keys it adds to its parent's (title, class, parent)."""

ESTIMATOR_SECTIONS: tuple[tuple[str, type, type | None], ...] = (
    ("[estimator]", EstimatorConfig, None),
    ('[estimator] with type = "ekf"', EkfConfig, EstimatorConfig),
    ('[estimator] with type = "mhe"', MheConfig, EstimatorConfig),
)
"""The estimators' options (nlmpc_mj.estimation.ESTIMATORS), each with the keys it adds to the shared ones."""

COMMAND = "python -m nlmpc_mj.config.docs --out docs/config.md"
"""The command that regenerates the committed page."""

_NAMES = {bool: "boolean", int: "integer", float: "float", str: "string"}


@dataclasses.dataclass(frozen=True)
class Key:
    """One config key: its dotted name, TOML type, default, constraints and documentation."""

    key: str
    type: str
    default: str
    constraints: str
    doc: str


@dataclasses.dataclass(frozen=True)
class Section:
    """One TOML table (or one variant of a table chosen by its ``type``), with its keys."""

    table: str
    title: str
    summary: str
    keys: tuple[Key, ...]


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _members(tp: Any) -> tuple[Any, ...]:
    """The members of a union (``X | Y`` or ``Union[X, Y]``), or the type itself."""
    if typing.get_origin(tp) in (Union, types.UnionType):
        return typing.get_args(tp)
    return (tp,)


def _tables(tp: Any) -> list[type]:
    """The dataclasses a field's type admits: a nested table, an optional one, or a union of variants."""
    return [m for m in _members(tp) if dataclasses.is_dataclass(m) and isinstance(m, type)]


def _type_name(tp: Any) -> str:
    """A field's type as it is written in TOML (None, which TOML cannot write, is left out)."""
    members = [m for m in _members(tp) if m is not type(None)]
    if len(members) > 1:
        return " \\| ".join(_type_name(m) for m in members)
    tp = members[0]
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " \\| ".join(json.dumps(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"[{_type_name(args[0])}, ...]"
        return "[" + ", ".join(_type_name(a) for a in args) + "]"
    if dataclasses.is_dataclass(tp) or origin is dict or (isinstance(tp, type) and issubclass(tp, Mapping)):
        return "table"
    if tp is Any:
        return "any"
    if origin is list:
        return f"[{_type_name(typing.get_args(tp)[0]) if typing.get_args(tp) else 'any'}, ...]"
    return _NAMES.get(tp, getattr(tp, "__name__", str(tp)))


def _value(value: Any) -> str:
    """A value as a TOML literal."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float) and not math.isfinite(value):
        return ("-" if value < 0 else "") + ("nan" if math.isnan(value) else "inf")
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {_value(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _matrix_value(rows: Sequence[Sequence[float]]) -> str:
    """A square matrix in its shortest accepted form: a number (times I), a diagonal, or full rows."""
    n = len(rows)
    if all(rows[i][j] == 0 for i in range(n) for j in range(n) if i != j):
        diagonal = [rows[i][i] for i in range(n)]
        return _value(diagonal[0]) if len(set(diagonal)) == 1 else _value(diagonal)
    return _value(rows)


def _default(f: dataclasses.Field[Any]) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:  # the loader fills it in from other keys, as its doc says
        return "resolved at load"
    if value is None:
        return "absent"
    if "matrix" in f.metadata:
        return f"`{_matrix_value(value)}`"
    return f"`{_value(value)}`"


def _constraints(meta: typing.Mapping[str, Any]) -> str:
    """The validation hints kept beside a field's doc, in words."""
    words = []
    for name, value in meta.items():
        if name in ("doc", "words", "strings", "plugins"):
            continue
        if name == "positive" and value:
            words.append("> 0")
        elif name == "minimum":
            words.append(f">= {_value(value)}")
        elif name == "bound":
            words.append(f"\\|value\\| <= {_value(value)}")
        elif name == "interval" and value:
            words.append("low < high")
        elif name == "matrix":
            words.append(f"{value}x{value}: a number (times I), a list (the diagonal) or {value} rows")
        elif name == "psd" and value:
            words.append("positive semi-definite")
        elif name == "mujoco" and value:
            words.append('needs `plant.type = "mujoco"`')
        elif name == "expression" and value:
            words.append("an expression in t")
        elif name == "registry":
            words.append(f"a registered {value}" + (" or module:attr" if meta.get("plugins", True) else ""))
        elif name == "table" and value:
            words.append("the plug-in's keys")
        elif name == "binds" and value:
            words.append("if set, an error (not dropped) where a --set or variant switches to a type without it")
        elif value is not False:
            words.append(f"{name} = {_value(value)}")
    return "; ".join(words)


def _cell(text: str) -> str:
    """Text for a Markdown table cell: one line, with its pipes escaped."""
    return " ".join(text.split()).replace("|", "\\|")


def _summary(cls: type) -> str:
    return " ".join((cls.__doc__ or "").split())


def _discriminator(cls: type) -> str | None:
    """The value of a variant's ``type`` field when it is a one-value literal (the table's selector)."""
    for f in dataclasses.fields(cls):
        if f.name == "type" and isinstance(f.default, str):
            args = typing.get_args(_hints(cls)[f.name])
            if args == (f.default,):
                return f.default
    return None


def sections(
    cls: type = ExperimentConfig, table: str = "", title: str | None = None, skip: type | None = None
) -> Iterator[Section]:
    """Every table of a config dataclass, outermost first, each with the keys it holds itself (but those of
    ``skip``, a parent class documented apart)."""
    hints = _hints(cls)
    keys: list[Key] = []
    nested: list[tuple[str, dataclasses.Field[Any], list[type]]] = []
    selector = _discriminator(cls)
    inherited = {f.name for f in dataclasses.fields(skip)} if skip is not None else set()
    for f in dataclasses.fields(cls):
        if f.name in inherited or f.metadata.get("internal"):
            continue
        key = f"{table}.{f.name}" if table else f.name
        variants = _tables(hints[f.name])
        if variants:
            nested.append((key, f, variants))
            continue
        doc = f.metadata.get("doc", "")
        if not doc and f.name == "type" and selector is not None:
            doc = f"Selects this variant of `[{table}]`."
        kind = "matrix" if "matrix" in f.metadata else _type_name(hints[f.name])
        for word in f.metadata.get("words", ()):  # strings the loader resolves to a value of the type
            kind += f" \\| {json.dumps(word)}"
        keys.append(Key(key, kind, _default(f), _constraints(f.metadata), _cell(doc)))
    yield Section(table, title or (f"[{table}]" if table else "top level"), _summary(cls), tuple(keys))
    for key, f, variants in nested:
        if variants == [ControllerOptions]:
            yield from controller_sections()
            continue
        if variants == [EstimatorConfig]:
            for i, (title, options, parent) in enumerate(ESTIMATOR_SECTIONS):
                for section in sections(options, key, title, skip=parent):
                    lead = _cell(f.metadata.get("doc", "")) if i == 0 else ""
                    yield dataclasses.replace(section, summary=" ".join(s for s in (lead, section.summary) if s))
            continue
        doc = _cell(f.metadata.get("doc", ""))
        optional = type(None) in _members(_hints(cls)[f.name])
        if len(variants) == 1:
            child = list(sections(variants[0], key))
            first = child[0]
            if optional:
                doc = f"{doc} Optional: absent unless given." if doc else "Optional: absent unless given."
            summary = " ".join(s for s in (doc, first.summary) if s)
            yield dataclasses.replace(first, summary=summary)
            yield from child[1:]
            continue
        for variant in variants:
            value = _discriminator(variant)
            label = f'[{key}] with type = "{value}"' if value else f"[{key}]: {variant.__name__}"
            yield from sections(variant, key, label)


def controller_sections() -> Iterator[Section]:
    """[controller]: the keys every controller has, then those each options class adds, then the params of
    every controller installed that nlmpc-mj does not ship."""
    from nlmpc_mj.controllers import CONTROLLERS

    for title, cls, parent in CONTROLLER_SECTIONS:
        yield from sections(cls, "controller", title, skip=parent)
    yield Section("controller", "[controller]: derived properties", DERIVED, DERIVED_KEYS)
    for name in CONTROLLERS.names():
        entry = CONTROLLERS.entry(name)
        if not entry.shipped:
            yield from entry_sections(name)


DERIVED = (
    "Read-only properties of every controller's options in Python (`config.controller.input_lower`), not keys "
    "of the file: what a plug-in reads for its input bounds."
)
DERIVED_KEYS = (
    Key(
        "controller.input_lower", "[float, float]", "from the bounds", "", "(u_bounds[0], w_bounds[0]) in [m/s, rad/s]."
    ),
    Key(
        "controller.input_upper", "[float, float]", "from the bounds", "", "(u_bounds[1], w_bounds[1]) in [m/s, rad/s]."
    ),
    Key(
        "controller.prediction_horizon",
        "integer",
        "0",
        "",
        "Of a feedback law: the samples of the reference it looks ahead, none (an MPC's is its key).",
    ),
)


def entry_sections(name: str, search: Sequence[str] = ()) -> Iterator[Section]:
    """The [controller.params] of a controller nlmpc-mj does not ship (an installed name, or module:attr), or of
    a registered entry's own options class."""
    from nlmpc_mj.config.plugins import params_schema
    from nlmpc_mj.controllers import CONTROLLERS
    from nlmpc_mj.registry import is_plugin

    if not is_plugin(name) and CONTROLLERS.entry(name).config_class is not None:
        cls = CONTROLLERS.entry(name).config_class
        assert cls is not None
        yield from sections(cls, "controller", f'[controller] with type = "{name}"', skip=ControllerOptions)
        return
    schema = params_schema(CONTROLLERS.target(name, search))
    summary = "Its own Params dataclass." if schema.declared else "Read from its signature's annotations and defaults."
    if schema.open:
        summary += " Other keys are passed on unchecked (**kwargs)."
    for section in sections(schema.cls, "controller.params", f'[controller.params] with type = "{name}"'):
        yield dataclasses.replace(section, summary=" ".join(s for s in (section.summary, summary) if s))


def render(plugins: Sequence[str] = ()) -> str:
    """The Markdown reference of every experiment-config key, as committed in docs/config.md; with the params of
    the ``module:attr`` plug-ins ``plugins`` after the installed ones."""
    lines = [
        "# Config reference",
        "",
        "<!-- Generated from the field docs in nlmpc_mj/config/schema.py and options.py; do not edit. -->",
        f"<!-- Regenerate: {COMMAND} -->",
        "",
        "Every key of an experiment's TOML file, generated from the field docs of the config dataclasses",
        "in `nlmpc_mj/config/schema.py` and `nlmpc_mj/config/options.py` (`tests/config/test_docs.py` fails",
        "when this page and the code disagree). `[controller]`'s keys depend on its `type`: the keys every",
        "controller has, then those of each controller's options class; a plug-in's `[controller.params]` are",
        "its own (docs/plugins.md), listed here for every installed one when the page is generated (and for",
        "`--plugin module:attr`). `[estimator]`'s keys depend on its `type` too: the keys every estimator has,",
        "then those each adds. A key is written in its table (`[controller]`, then `u_bounds = [-1.0, 1.0]`) or",
        "dotted on the command line (`--set controller.u_bounds=[-1.0,1.0]`). Unknown keys, wrong types",
        "and values outside the constraints are errors at load time. Defaults: *absent* means no value",
        "unless one is given (TOML has no null), and the meaning says what that means; *resolved at load*",
        "means the default depends on other keys and the loader fills it in, as the meaning says.",
        "",
        "Sweep files (`nlmpc-mj sweep`, `nlmpc-mj margin`) have keys of their own: see",
        '[robustness.md, Sweep files](robustness.md#sweep-files). The `"robot"` values of',
        "`controller.du_max` and `controller.lateral_accel_max` are derived in",
        "[robot_limits.md](robot_limits.md). How the loader validates a file, and what the resolved types",
        "mean: [config_validation.md](config_validation.md).",
    ]
    every = list(sections())
    for spec in plugins:
        every += entry_sections(spec, [str(Path.cwd())])
    for section in every:
        lines += ["", f"## `{section.title}`" if section.table else "## Top level", ""]
        if section.summary:
            lines += [section.summary, ""]
        if not section.keys:
            lines.pop()  # no table: the summary is all
            continue
        lines += ["| key | type | default | constraints | meaning |", "|---|---|---|---|---|"]
        for k in section.keys:
            lines.append(f"| `{k.key}` | {k.type} | {k.default} | {k.constraints} | {k.doc} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Print the Markdown reference of every config key.")
    parser.add_argument("--out", type=Path, help="write it to this file (e.g. docs/config.md) instead of stdout")
    parser.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE:ATTR",
        help="also document this plug-in's [controller.params] (imported from the working folder); repeatable",
    )
    args = parser.parse_args(argv)
    text = render(args.plugin)
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
