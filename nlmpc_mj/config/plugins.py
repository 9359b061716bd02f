"""Plug-in params: what a controller nlmpc-mj does not ship declares it takes, checked by the one converter.

A plug-in ``attr`` (``module:attr``, or an installed package's entry point) is called as
``attr(config, reference, **params)``. Its ``[controller.params]`` are checked at load time, without
building it, against either

- ``attr.Params``: a frozen dataclass whose fields are the keywords (types, defaults, and optionally
  :func:`~nlmpc_mj.config.options.doc` metadata: units, constraints), or
- ``attr``'s signature: each keyword after ``config`` and ``reference``, typed by its annotation, else by
  its default's type (a float default takes any number), else any TOML value; a keyword without a
  default is required, and ``**kwargs`` lets other keys through unchecked.

The checked values are stored as plain values (:class:`~nlmpc_mj.config.options.Params`), never an
instance of the plug-in's class: a config is pickled to sweep workers before they can import the plug-in.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from collections.abc import Callable, Mapping
from typing import Any

from nlmpc_mj.config.convert import convert, fields, supported
from nlmpc_mj.config.options import Params, thaw
from nlmpc_mj.errors import ConfigError

__all__ = ["ParamsSchema", "check_params", "params_schema"]

_SKIPPED = 2
"""The positional arguments every controller factory takes first: config, reference."""


@dataclasses.dataclass(frozen=True)
class ParamsSchema:
    """The keywords a plug-in takes.

    Attributes:
        cls: A frozen dataclass of them (the plug-in's own ``Params``, or one made from its signature).
        open: Whether other keywords are accepted too (``**kwargs``), unchecked.
        declared: Whether ``cls`` is the plug-in's own ``Params`` (not read from its signature).
    """

    cls: type
    open: bool
    declared: bool

    @property
    def required(self) -> list[str]:
        """The keywords without a default."""
        return [
            f.name
            for f in dataclasses.fields(self.cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]


@functools.cache
def params_schema(factory: Callable[..., Any]) -> ParamsSchema:
    """What ``factory`` takes as ``**params``: its ``Params`` dataclass, or its signature's keywords."""
    declared = getattr(factory, "Params", None)
    if isinstance(declared, type) and dataclasses.is_dataclass(declared):
        return ParamsSchema(declared, False, True)
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):  # a builtin or an object without a signature: accept anything
        return ParamsSchema(_empty(), True, False)
    hints = _hints(factory)
    specs: list[tuple[str, Any, Any]] = []
    open_ = False
    for i, p in enumerate(signature.parameters.values()):
        if p.kind is p.VAR_KEYWORD:
            open_ = True
            continue
        if p.kind is p.VAR_POSITIONAL or (i < _SKIPPED and p.kind is not p.KEYWORD_ONLY):
            continue
        hint = hints.get(p.name, _hint_of(p.default))
        if not supported(hint):  # an annotation the converter has no rule for (np.ndarray, dict[...]): unchecked
            hint = Any
        if p.default is p.empty:
            default = dataclasses.field()
        elif isinstance(p.default, list | dict | set):  # a mutable default (the plug-in's own business)
            default = dataclasses.field(default_factory=functools.partial(lambda d: d, p.default))
        else:
            default = dataclasses.field(default=p.default)
        specs.append((p.name, hint, default))
    # Required keywords first: a dataclass cannot have a field without a default after one with.
    specs.sort(
        key=lambda spec: (
            spec[2].default is not dataclasses.MISSING or spec[2].default_factory is not dataclasses.MISSING
        )
    )
    name = getattr(factory, "__name__", "plugin")
    cls = dataclasses.make_dataclass(f"{name}Params", specs, frozen=True)
    cls.__doc__ = f"The keywords of {name}."  # not make_dataclass's signature, which docs/config.md would show
    return ParamsSchema(cls, open_, False)


def _empty() -> type:
    cls = dataclasses.make_dataclass("Params", [], frozen=True)
    cls.__doc__ = "No keywords read (the callable has no signature)."
    return cls


def _hints(factory: Callable[..., Any]) -> dict[str, Any]:
    """The resolved annotations of ``factory`` (of its ``__init__`` for a class); none if they do not resolve."""
    target = factory.__init__ if isinstance(factory, type) else factory  # type: ignore[misc]
    try:
        return typing.get_type_hints(target)
    except Exception:  # a plug-in's annotation that does not resolve: fall back on the defaults' types
        return {}


def _hint_of(default: Any) -> Any:
    """The type a keyword's default implies: a float takes any number (converted), a bool true or false."""
    if default is inspect.Parameter.empty or default is None:
        return Any
    if isinstance(default, bool | int | float | str):
        return type(default)
    return Any


def check_params(factory: Callable[..., Any], raw: Mapping[str, Any], name: str, source: str) -> Params:
    """``raw`` ([controller.params]) checked against what ``factory`` takes: the values it is called with.

    Args:
        factory: The plug-in.
        raw: The params given (TOML values).
        name: The plug-in's name (``controller.type``), for messages.
        source: The file, named in errors (the caller attributes them to what set the key).

    Raises:
        ConfigError: at ``controller.params.KEY``: an unknown or missing keyword, or a bad value.
    """
    schema = params_schema(factory)
    known, hints = fields(schema.cls)
    checked: dict[str, Any] = {}
    for key, value in raw.items():
        where = f"controller.params.{key}"
        if key not in known:
            if schema.open:
                checked[key] = thaw(value)
                continue
            valid = ", ".join(sorted(known)) or "none"
            raise ConfigError(source, where, f"{name} takes no keyword {key!r}; valid keys: {valid}")
        checked[key] = convert(thaw(value), hints[key], known[key].metadata, where, source)
    for key in schema.required:
        if key not in raw:
            raise ConfigError(source, f"controller.params.{key}", f"{name} needs it (a keyword without a default)")
    return Params(checked)
