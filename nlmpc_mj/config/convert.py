"""The one converter: a TOML value to the typed value of a dataclass field, with the field's metadata checks.

Every key of every config table (a shipped controller's, a plug-in's ``params``, a variant's value) goes
through :func:`convert`; a problem is a :class:`~nlmpc_mj.errors.ConfigError` naming the source, the dotted
key and what would be valid. The metadata hints are :func:`nlmpc_mj.config.options.doc`'s.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, Literal, NoReturn, TypeVar

import numpy as np

from nlmpc_mj.config.expression import ExpressionError, compile_expression
from nlmpc_mj.config.options import Params, freeze
from nlmpc_mj.errors import ConfigError

__all__ = ["build", "convert", "fields", "table", "values"]

T = TypeVar("T")
Fail = Callable[[str], NoReturn]
"""Raises the ConfigError of one key with the problem given."""


def table(value: Any, key: str, source: str) -> dict[str, Any]:
    """``value`` as a TOML table (a dict), or the ConfigError of ``key`` in ``source`` that it is not one."""
    if not isinstance(value, dict):
        raise ConfigError(source, key, f"expected a table, got {type(value).__name__}")
    return value


def build(cls: type[T], raw: dict[str, Any], prefix: str, source: str, **resolved: Any) -> T:
    """``cls`` from a table's keys, with the already built or resolved values ``resolved``."""
    return cls(**values(cls, raw, prefix, source), **resolved)


def values(cls: type, raw: dict[str, Any], prefix: str, source: str) -> dict[str, Any]:
    """A table's values converted to the types of ``cls`` (the keys under ``prefix``, errors against ``source``)."""
    fields_, hints = fields(cls)
    unknown = sorted(set(raw) - set(fields_))
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise ConfigError(source, key, f"unknown key; valid keys: {', '.join(sorted(fields_))}")
    values = {}
    for name, value in raw.items():
        key = f"{prefix}.{name}" if prefix else name
        values[name] = convert(value, hints[name], fields_[name].metadata, key, source)
    return values


def fields(cls: Any) -> tuple[dict[str, dataclasses.Field[Any]], dict[str, Any]]:
    """A dataclass's fields (but internal ones), and the types a file may give for them: the type hint, or a
    field's ``words`` besides (get_type_hints is slow: once per class)."""
    return _fields(cls)


@functools.cache
def _fields(cls: Any) -> tuple[dict[str, dataclasses.Field[Any]], dict[str, Any]]:
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    hints = typing.get_type_hints(cls)
    for name, f in fields.items():
        if "words" in f.metadata:
            hints[name] = hints[name] | Literal[tuple(f.metadata["words"])]
    return fields, hints


def supported(hint: Any) -> bool:
    """Whether :func:`convert` converts values of the type ``hint`` (a plug-in's annotation may be any type)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return all(supported(a) for a in args if a is not type(None))
    if origin is Literal or hint in (Any, bool, int, float, str):
        return True
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return True
    if origin is list or (origin is tuple and len(args) == 2 and args[1] is Ellipsis):
        return not args or supported(args[0])
    if origin is tuple:
        return all(a in (int, float) for a in args)
    return False


def convert(value: Any, hint: Any, meta: Mapping[str, Any], key: str, source: str) -> Any:
    """A TOML value as the type ``hint``, checked against the field's metadata ``meta`` (its constraints).

    Args:
        value: What the file, a ``--set`` or a variant gives (TOML's types: numbers, strings, booleans,
            lists, tables as dicts).
        hint: The field's type (a dataclass is built from a table; Literal, bool, int, float, str, tuples
            of numbers, lists; a union tries its members).
        meta: The field's metadata (:func:`nlmpc_mj.config.schema.doc`).
        key: The dotted key, for the error.
        source: Where the value came from (a file, a ``--set``), for the error.

    Raises:
        ConfigError: the value is not of the type or breaks a constraint: one line naming ``source`` and ``key``.
    """

    def fail(problem: str) -> NoReturn:
        raise ConfigError(source, key, problem)

    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        if len(members) == 1:
            return convert(value, members[0], meta, key, source)
        problems = {}
        for member in members:
            try:
                return convert(value, member, meta, key, source)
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
        return build(hint, table(value, key, source), key, source)
    if hint is Any:  # a plug-in's keyword without an annotation or a default: any TOML value
        return freeze(value)
    if meta.get("table"):
        return Params(table(value, key, source))
    if meta.get("strings"):
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            fail(f"expected a list of strings, got {value!r}")
        return tuple(value)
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
    if origin is list or (origin is tuple and len(args) == 2 and args[1] is Ellipsis):
        if not isinstance(value, list):
            fail(f"expected a list, got {value!r}")
        return tuple(convert(v, args[0] if args else Any, meta, key, source) for v in value)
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
