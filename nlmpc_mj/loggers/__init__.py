"""Loggers: where a run's samples go besides the in-memory result (Rerun in its own module)."""

from nlmpc_mj.loggers.base import Logger, NullLogger

__all__ = ["Logger", "NullLogger"]
