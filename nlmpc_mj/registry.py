"""Registries: the names a config may give for a controller, a plant, a reference or an estimator, and plug-ins.

A kind (``controller.type``, ``plant.type``, ``reference.type``) names one of three things:

- a shipped entry, registered where it is defined (:mod:`nlmpc_mj.controllers`, :mod:`nlmpc_mj.plants`,
  :mod:`nlmpc_mj.references`);
- an entry point of an installed package, in the group ``nlmpc_mj.controllers`` (``...plants``,
  ``...references``): ``mine = "mypkg.ctrl:Mine"`` in its ``pyproject.toml`` makes ``type = "mine"``
  work in every process that has the package;
- ``module:attr``, imported with the given folders first on ``sys.path`` (the loader gives the config
  file's folder). docs/plugins.md states the contract each kind's ``attr`` must keep.

The estimators (``estimator.type``, :mod:`nlmpc_mj.estimation`) are shipped names only.

Lookups are by name only, so a config that names a plug-in can be pickled to another process or a
Dask worker and resolved there.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import re
import sys
import typing
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from nlmpc_mj.errors import NlmpcMjError

F = TypeVar("F", bound=Callable[..., Any])

_PLUGIN = re.compile(r"(?P<module>[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*):(?P<attr>[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)")


class PluginError(NlmpcMjError, LookupError):
    """A name is not registered, or a ``module:attr`` plug-in cannot be loaded; the message is one line."""


def is_plugin(name: str) -> bool:
    """Whether ``name`` has the ``module:attr`` form of a plug-in (not a registered name)."""
    return ":" in name


@dataclass(frozen=True)
class Entry(Generic[F]):
    """A registered name: a factory and its own options class (safe-control-gym's entry point and config
    entry point; mjlab's term and its cfg).

    Attributes:
        name: What a config gives as its type.
        factory: What builds it (the kind's contract; docs/plugins.md).
        summary: One line for error messages and docs.
        shipped: Part of nlmpc-mj (not an entry point or a plug-in).
        config_class: The frozen dataclass of its options (its table's keys), or None for a controller that
            takes criterion (5)'s keys and checked ``params`` (:class:`nlmpc_mj.config.options.PluginConfig`).
        point: The entry point it was read from, if any (loaded when first needed).
    """

    name: str
    factory: F
    summary: str
    shipped: bool = True
    config_class: type | None = None
    point: importlib.metadata.EntryPoint | None = None


class Registry(Generic[F]):
    """The names of one kind, with their factories.

    Args:
        kind: The config key the names are given in, e.g. ``controller.type`` (named in errors).
        group: The entry-point group of installed packages' names, e.g. ``nlmpc_mj.controllers``; None for a
            kind of shipped names only (no entry points, no ``module:attr``: the estimators).
    """

    def __init__(self, kind: str, group: str | None) -> None:
        self.kind = kind
        self.group = group
        self._entries: dict[str, Entry[F]] = {}
        self._entry_points_read = False

    def register(
        self, name: str, factory: F, summary: str = "", *, shipped: bool = False, config_class: type | None = None
    ) -> F:
        """Register ``factory`` as ``name`` in this process (for every process: an entry point).

        Args:
            name: The type a config gives.
            factory: What builds it.
            summary: One line for messages and docs.
            shipped: Part of nlmpc-mj.
            config_class: Its options dataclass (see :class:`Entry`).

        Raises:
            ValueError: ``name`` is taken, or has the ``module:attr`` form.
        """
        if is_plugin(name) or not name:
            raise ValueError(f"{self.kind} name {name!r} must be a plain word, not module:attr")
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        self._entries[name] = Entry(name, factory, summary, shipped, config_class)
        return factory

    def names(self) -> list[str]:
        """Every registered name: the shipped ones first, then entry points and names registered at run time."""
        self._read_entry_points()
        return list(self._entries)

    def shipped(self) -> list[str]:
        """The names nlmpc-mj ships."""
        return [name for name, entry in self._entries.items() if entry.shipped]

    def entry(self, name: str) -> Entry[F]:
        """The registered entry of ``name``.

        Raises:
            PluginError: ``name`` is not registered (the message lists the valid names).
        """
        if name not in self._entries:
            self._read_entry_points()
        if name not in self._entries:
            raise PluginError(f"unknown type {name!r}; valid: {self.valid()}")
        return self._entries[name]

    def valid(self) -> str:
        """The valid values, as an error message lists them."""
        if self.group is None:
            return ", ".join(self.names())
        return ", ".join(self.names()) + ", or module:attr (a plug-in; docs/plugins.md)"

    def resolve(self, name: str, search: Sequence[str] = ()) -> Callable[..., Any]:
        """The factory of a registered name, or the attribute a ``module:attr`` plug-in names.

        Args:
            name: A registered name or ``module:attr``.
            search: Folders put first on ``sys.path`` while a plug-in's module is imported.

        Raises:
            PluginError: unknown name, malformed ``module:attr``, a module that does not import (its error in
                one line), or an attribute that is missing or not callable.
        """
        if not is_plugin(name) or self.group is None:
            return self.entry(name).factory
        return load_attr(name, search)

    def target(self, name: str, search: Sequence[str] = ()) -> Callable[..., Any]:
        """What :meth:`resolve` gives, with an entry point's object loaded (not its lazy factory): the callable
        whose ``Params`` or signature says what it takes.

        Raises:
            PluginError: as :meth:`resolve`, or an entry point that does not load.
        """
        if is_plugin(name) and self.group is not None:
            return load_attr(name, search)
        entry = self.entry(name)
        if entry.point is None:
            return entry.factory
        return _load(entry.point)

    def _read_entry_points(self) -> None:
        if self._entry_points_read or self.group is None:
            return
        self._entry_points_read = True
        for point in importlib.metadata.entry_points(group=self.group):
            if point.name not in self._entries and not is_plugin(point.name):
                factory = typing.cast(F, _lazy(point))
                self._entries[point.name] = Entry(point.name, factory, f"entry point {point.value}", False, None, point)


def _lazy(point: importlib.metadata.EntryPoint) -> Callable[..., Any]:
    """A factory that loads an entry point when first called (so that listing names imports nothing)."""

    def factory(*args: Any, **kwargs: Any) -> Any:
        return _load(point)(*args, **kwargs)

    return factory


def _load(point: importlib.metadata.EntryPoint) -> Callable[..., Any]:
    try:
        return typing.cast(Callable[..., Any], point.load())
    except Exception as exc:
        raise PluginError(f"entry point {point.name} = {point.value!r} does not load: {one_line(exc)}") from None


def load_attr(spec: str, search: Iterable[str] = ()) -> Callable[..., Any]:
    """The callable ``module:attr`` names, its module imported with ``search`` first on ``sys.path``.

    The folders stay on ``sys.path`` (at its front), so that the plug-in's own imports of modules beside
    it work when they run later. A module already imported is reused (Python's own cache), so two
    plug-in folders should not hold modules of one name.

    Raises:
        PluginError: malformed spec, the module does not import, the attribute is missing or not callable.
    """
    match = _PLUGIN.fullmatch(spec)
    if match is None:
        raise PluginError(f"{spec!r} is not module:attr (e.g. 'mypkg.ctrl:Mine'): dotted names on each side")
    module_name, attr = match["module"], match["attr"]
    module = _import(module_name, list(search))
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            where = getattr(module, "__file__", None) or module_name
            raise PluginError(f"module {module_name!r} ({where}) has no attribute {attr!r}")
        target = getattr(target, part)
    if not callable(target):
        raise PluginError(f"{spec} is a {type(target).__name__}, not callable")
    return target


def _import(module_name: str, search: list[str]) -> Any:
    for folder in reversed(search):
        if folder in sys.path:
            sys.path.remove(folder)
        sys.path.insert(0, folder)
    try:
        return importlib.import_module(module_name)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # the user's module: any error it raises while importing, sys.exit too
        where = f" (searched first: {', '.join(search)})" if search and isinstance(exc, ModuleNotFoundError) else ""
        raise PluginError(f"module {module_name!r} does not import: {one_line(exc)}{where}") from None


def one_line(exc: BaseException) -> str:
    """An exception as one line: its type and the first line of its message."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
