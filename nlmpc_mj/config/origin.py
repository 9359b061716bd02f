"""Where each value of a config came from (the file, a ``--set``, a variant), and the errors that say so.

A config keeps its :class:`Provenance` (plain strings, so that it pickles to any worker), so that a problem
found after loading (a plug-in's ``dt`` when the run builds it, a variant's value) is blamed on what gave
the value, as the loader blames it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from nlmpc_mj.errors import ConfigError


@dataclass(frozen=True)
class Setter:
    """What set a key (and every key under it) after the file.

    Attributes:
        key: The dotted key set, e.g. ``controller.dt`` (or a table, ``reference``).
        source: Named in errors: ``--set``, or the file and table of a variant (a sweep's).
        override: The ``KEY=VALUE`` of a ``--set``, else None.
        layer: 0 for the ``--set`` overrides of a file, then one more for each variant made of it: a problem
            between keys is blamed on the latest layer's key.
    """

    key: str
    source: str
    override: str | None = None
    layer: int = 0


@dataclass(frozen=True)
class Provenance:
    """The origin of a config's values, kept on the config (``ExperimentConfig.provenance``).

    Attributes:
        source: The experiment file (named in errors about the values it gave).
        given: Every dotted key given, by the file or later; the others are defaults.
        words: (dotted key, word) of the values given as words the loader resolves (``du_max = "robot"``),
            resolved again when a variant changes what they follow (``controller.dt``).
        setters: What set keys after the file, in order (the last one of a key wins).
    """

    source: str = "<built in Python>"
    given: frozenset[str] = frozenset()
    words: tuple[tuple[str, str], ...] = ()
    setters: tuple[Setter, ...] = field(default=())


class Origin:
    """The errors of a config's keys, each against what gave the key.

    Args:
        provenance: Where the values came from.
    """

    def __init__(self, provenance: Provenance) -> None:
        self.source = provenance.source
        self.given = set(provenance.given)
        self.setters = list(provenance.setters)
        self.derived: dict[str, str] = {}
        """Keys not given whose default is another key's value or follows from it (controller.dt of a feedback
        law: plant.timestep)."""

    @classmethod
    def of_file(cls, source: str, raw: Mapping[str, Any], overrides: Iterable[str] | None = None) -> Origin:
        """The origin of a parsed file with ``--set`` overrides applied (``raw`` holds the keys given)."""
        setters = tuple(Setter(item.partition("=")[0].strip(), "--set", item) for item in overrides or [])
        return cls(Provenance(source, frozenset(dotted_keys(raw)), (), setters))

    def provenance(self, words: Mapping[str, str]) -> Provenance:
        """What the config keeps of this origin, with the words resolved."""
        return Provenance(self.source, frozenset(self.given), tuple(sorted(words.items())), tuple(self.setters))

    def setter_for(self, key: str) -> Setter | None:
        """What set ``key`` after the file: the key itself, a table holding it, or a member of it (the last)."""
        found = None
        for setter in self.setters:
            k = setter.key
            if k == key or key.startswith(k + ".") or k.startswith(key + "."):
                found = setter
        return found

    def override_for(self, key: str) -> str | None:
        """The ``--set`` (or variant) that set ``key``, as its setter is named; None for the file's."""
        setter = self.setter_for(key)
        if setter is None:
            return None
        return setter.override if setter.override is not None else setter.source

    def error(self, key: str, problem: str) -> ConfigError:
        """The error of ``key``, against what set it, else the file."""
        setter = self.setter_for(key)
        if setter is not None:
            return ConfigError(setter.source, key, problem, override=setter.override)
        return ConfigError(self.source, key, problem)

    def blame(self, problems: Mapping[str, str]) -> ConfigError:
        """The error of a problem between several keys, each with the problem said from its side: against the
        first key set after the file (by the latest variant, if several set keys), else the first key given (in
        the file), else the first key."""
        keys = list(problems)
        layers = {k: setter.layer for k in keys if (setter := self.setter_for(k)) is not None}
        key = next((k for k in keys if k in layers and layers[k] == max(layers.values())), None)
        if key is None:  # a default that follows from an overridden key: that key, with the default named
            for k in keys:
                source = self._default_source(k)
                if source is not None:
                    return self.error(source, f"{k} defaults to it, and {k} {problems[k]}")
        if key is None:
            key = next((k for k in keys if k in self.given), keys[0])
        return self.error(key, problems[key])

    def _default_source(self, key: str) -> str | None:
        """The overridden key whose value ``key``'s default follows, through defaults of defaults."""
        seen = set()
        while key in self.derived and key not in self.given and key not in seen:
            seen.add(key)
            key = self.derived[key]
            if self.setter_for(key):
                return key
        return None

    def attribute(self, exc: ConfigError) -> ConfigError:
        """``exc`` (raised against the file) against what set its key, if something did."""
        if exc.override is None and exc.source == self.source and exc.key:
            return self.error(exc.key, exc.problem)
        return exc


def dotted_keys(raw: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Every key of a nested table, dotted, tables and their members."""
    out = []
    for k, v in raw.items():
        key = f"{prefix}{k}"
        out.append(key)
        if isinstance(v, Mapping):
            out += dotted_keys(v, key + ".")
    return out
