"""Exceptions of nlmpc-mj: one base class, and the config error the CLI turns into exit status 2."""

from __future__ import annotations


class NlmpcMjError(Exception):
    """Base class of every error nlmpc-mj raises on purpose."""


class ConfigError(NlmpcMjError):
    """A config file, key or value is wrong.

    Args:
        source: The file (or ``--set``) the value came from.
        key: The dotted key, e.g. ``controller.dt``; ``""`` for the whole file.
        problem: What is wrong, and what would be valid.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The message the CLI prints: ``<file>: <key>: <problem>``."""
        parts = [self.source, self.key, self.problem] if self.key else [self.source, self.problem]
        return ": ".join(parts)


class OutputError(NlmpcMjError):
    """An output path cannot be created or written."""
