"""Requirements as signal temporal logic: RTAMT parses each formula and computes its robustness degree.

A formula is RTAMT's STL (its discrete-time semantics) over the run's signals (:mod:`.signals`): predicates
``signal < c`` (``<=``, ``>``, ``>=``, ``==``, ``!==``) and arithmetic on signals (``abs``, ``+``, ...), the
Boolean connectives (``not``, ``and``, ``or``, ``->``), and the temporal operators ``always[a,b]``,
``eventually[a,b]``, ``until[a,b]`` (bounds in seconds from the time at which the operator is read), and
without bounds to the end of the run. A formula holds at t = 0: its robustness is read there. Positive
robustness is the margin by which the run satisfies it; negative, by how much it fails it (in the unit of the
predicates' signals). RTAMT's discrete time needs every bound to be a whole number of the monitor's samples (the control samples,
:func:`.signals.monitor_period`).

Parsing costs milliseconds, evaluating a run's signals a fraction of one; a process parses each formula once
(:func:`monitor`) and evaluates it for every run.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["FormulaError", "Monitor", "horizon", "monitor"]

_TOLERANCE = 1e-9
"""Relative tolerance of "a whole number of samples"."""


class FormulaError(ValueError):
    """A formula that does not parse, names an unknown signal, or cannot be read on the run's grid."""


@dataclass(frozen=True)
class Monitor:
    """A parsed formula, ready to evaluate runs' signals.

    Attributes:
        formula: The formula as written.
        signals: The signals it names, sorted.
        horizon: How far past t = 0 it reads the signals, in [s] (an unbounded operator counts 0: it reads
            to the end of the run, whatever its length).
    """

    formula: str
    signals: tuple[str, ...]
    horizon: float
    _spec: Any

    def robustness(self, samples: Mapping[str, np.ndarray]) -> float:
        """The formula's robustness at t = 0 over ``samples`` (each signal on the control grid, with "t")."""
        data: dict[str, list[float]] = {"time": [float(v) for v in samples["t"]]}
        for name in self.signals:
            data[name] = [float(v) for v in samples[name]]
        return float(self._spec.evaluate(data)[0][1])


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """RTAMT logs an undeclared variable as a warning on the root logger (before it fails): not shown."""
    previous = logging.root.manager.disable
    logging.disable(logging.WARNING)
    try:
        yield
    finally:
        logging.disable(previous)


@functools.lru_cache(maxsize=256)
def monitor(formula: str, known: tuple[str, ...], dt: float) -> Monitor:
    """The formula parsed for signals named ``known`` sampled every ``dt`` [s] (cached per process).

    Raises:
        FormulaError: It does not parse, names a signal not in ``known`` (the message names the valid ones), or
            has a bound that is not a whole number of samples of ``dt``.
    """
    import rtamt
    from rtamt.exception.exception import RTAMTException

    named = _names(formula)
    unknown = sorted(n for n in named if n not in known)
    if unknown:
        raise FormulaError(f"unknown signal {unknown[0]!r}; valid signals: {', '.join(known)}")
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in sorted(named):
        spec.declare_var(name, "float")
    spec.spec = formula
    milliseconds = dt * 1e3
    spec.set_sampling_period(milliseconds, "ms", 0.1)
    try:
        with _quiet():
            spec.parse()
    except (RTAMTException, Exception) as exc:  # RTAMT raises its own and antlr's errors
        raise FormulaError(f"does not parse: {_first_line(exc)}") from None
    bounds = _bounds(spec.ast.specs[0])
    for bound in bounds:
        ratio = bound / dt
        if abs(ratio - round(ratio)) > _TOLERANCE * max(1.0, ratio):
            raise FormulaError(f"the bound {bound:g} s is not a whole number of the monitor's samples (every {dt:g} s)")
    return Monitor(formula, tuple(sorted(named)), horizon(spec.ast.specs[0], dt), spec)


def _first_line(exc: BaseException) -> str:
    text = str(exc).replace("RTAMT Exception: ", "").strip()
    line = text.splitlines()[0] if text else type(exc).__name__
    return line.split(" expecting ")[0]  # ANTLR's list of every token it would take is not a hint


def _names(formula: str) -> set[str]:
    """The identifiers of a formula that are not RTAMT's words: the signals it names."""
    import re

    words = {
        "always", "eventually", "until", "unless", "since", "once", "historically", "next", "prev", "not", "and",
        "or", "xor", "implies", "iff", "abs", "sqrt", "exp", "pow", "rise", "fall", "true", "false", "G", "F", "U",
        "X", "H", "O", "S", "s", "ms", "us", "ns",
    }  # fmt: skip
    names = set(re.findall(r"(?<![\w.])([A-Za-z_][A-Za-z0-9_]*)", formula))
    return {n for n in names if n not in words}


def _children(node: Any) -> list[Any]:
    return list(getattr(node, "children", []) or [])


def _interval(node: Any) -> tuple[float, float] | None:
    """A timed operator's [begin, end] in seconds, or None for a node without one."""
    begin, end = getattr(node, "begin", None), getattr(node, "end", None)
    if begin is None or end is None:
        return None
    scale = {"": 1.0, "s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
    b_unit = getattr(node, "begin_unit", "") or ""
    e_unit = getattr(node, "end_unit", "") or ""
    return float(begin) * scale.get(b_unit, 1.0), float(end) * scale.get(e_unit, 1.0)


def _bounds(node: Any) -> list[float]:
    interval = _interval(node)
    own = list(interval) if interval is not None else []
    return own + [b for child in _children(node) for b in _bounds(child)]


def horizon(node: Any, dt: float) -> float:
    """How far into the future a formula's node reads, in [s]: its timed operators' ends, nested, summed; a
    next operator one sample; past-time operators read no future."""
    kind = type(node).__name__
    below = max((horizon(child, dt) for child in _children(node)), default=0.0)
    interval = _interval(node)
    if kind in ("TimedAlways", "TimedEventually", "TimedUntil", "TimedUnless") and interval is not None:
        return interval[1] + below
    if kind in ("Next", "StrongNext"):
        return dt + below
    return below


def finite(value: float) -> float | None:
    """A robustness for JSON: None where it is not finite."""
    return value if math.isfinite(value) else None
