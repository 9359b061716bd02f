"""Exceptions of nlmpc-mj: one base class, and the config error the CLI turns into exit status 2."""

from __future__ import annotations


class NlmpcMjError(Exception):
    """Base class of every error nlmpc-mj raises on purpose."""


class ConfigError(NlmpcMjError):
    """A config file, key or value is wrong.

    Args:
        source: The file the value came from, or ``--set`` for a value from an override.
        key: The dotted key that is wrong, e.g. ``controller.dt``; ``""`` for the whole file.
        problem: What is wrong, and what would be valid.
        override: The ``KEY=VALUE`` override the value came from, if it came from one.
    """

    def __init__(self, source: str, key: str, problem: str, override: str | None = None) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        self.override = override
        super().__init__(self.one_line())

    def __reduce__(self):  # pickled across processes (a sweep's workers) with its fields, not its message
        return (type(self), (self.source, self.key, self.problem, self.override))

    def one_line(self) -> str:
        """The message the CLI prints: ``<file>: <key>: <problem>``, or ``--set KEY=VALUE: <problem>`` for an
        override (with the key where it is not the override's own, e.g. a table's member)."""
        if self.override is not None:
            own = self.override.partition("=")[0].strip()
            named = self.key not in ("", own, self.override)
            parts = [f"--set {self.override}", self.key, self.problem] if named else []
            return ": ".join(parts or [f"--set {self.override}", self.problem])
        parts = [self.source, self.key, self.problem] if self.key else [self.source, self.problem]
        return ": ".join(parts)


class OutputError(NlmpcMjError):
    """An output path cannot be created or written."""
