"""Requirements as signal temporal logic: RTAMT parses each formula; its robustness is RTAMT's discrete-time one.

A formula is RTAMT's STL over the run's signals (:mod:`.signals`): predicates ``signal < c`` (``<=``, ``>``,
``>=``, ``==``, ``!==``) and arithmetic on signals (``abs``, ``sqrt``, ``exp``, ``pow``, ``+``, ``-``, ``*``,
``/``), the Boolean connectives (``not``, ``and``, ``or``, ``->``, ``<->``, ``xor``), and the temporal operators
``always[a,b]``, ``eventually[a,b]``, ``until[a,b]`` (bounds in seconds from the time at which the operator is
read), and without bounds to the end of the run. A formula holds at t = 0: its robustness is read there.
Positive robustness is the margin by which the run satisfies it; negative, by how much it fails it (in the unit
of the predicates' signals). RTAMT's discrete time needs every bound to be a whole number of the monitor's
samples (the control samples, :func:`.signals.monitor_period`).

RTAMT parses (the field's grammar: the formulas PSY-TaLiRo takes). Its own offline interpreter loops in Python:
about 50 us per sample for an always, and its bounded until is quadratic in the window (7 s for one formula on a
10 s run sampled every 20 ms; benchmarks/requirements.py). So the parsed formula is evaluated here with NumPy,
node by node, with RTAMT's discrete-time semantics (its windows, and its padding past the end of the trace);
tests check this against RTAMT's interpreter on random formulas. A formula with a node this evaluator has no
rule for (the past-time operators, rise and fall) is evaluated by RTAMT's interpreter.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
from collections.abc import Callable, Iterator, Mapping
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
        period: The signals' sample period in [s].
    """

    formula: str
    signals: tuple[str, ...]
    horizon: float
    period: float
    _spec: Any
    _fast: bool

    def robustness(self, samples: Mapping[str, np.ndarray]) -> float:
        """The formula's robustness at t = 0 over ``samples`` (each signal on the monitor's grid, with "t")."""
        if self._fast:
            n = len(samples["t"])
            signals = {name: np.asarray(samples[name], dtype=float) for name in self.signals}
            with np.errstate(invalid="ignore", divide="ignore"):  # sqrt of a negative signal: NaN, reported
                return float(_robustness(self._spec.ast.specs[0], signals, n, self.period)[0])
        return self.interpreted(samples)

    def interpreted(self, samples: Mapping[str, np.ndarray]) -> float:
        """The same by RTAMT's own interpreter (the reference the NumPy evaluation is tested against)."""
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
    spec.set_sampling_period(round(dt * 1e6), "us", 0.1)  # whole microseconds: RTAMT divides exactly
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
    top = spec.ast.specs[0]
    ahead = _unbounded_ahead(top, dt)
    if ahead is not None:
        operator, reach = ahead
        raise FormulaError(
            f"'{operator}' without bounds reads its operand to the end of the run, and the operand reads {reach:g} s "
            f"past each instant: past the run's end; give it bounds that stop {reach:g} s before the end"
        )
    return Monitor(formula, tuple(sorted(named)), horizon(top, dt), dt, spec, _supported(top))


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


def _unbounded_ahead(node: Any, dt: float) -> tuple[str, float] | None:
    """An unbounded future operator whose operand reads ahead (its name and how far, [s]), or None: read to the
    end of the run, that operand would read past it at the last samples (RTAMT's padding then decides)."""
    kind = type(node).__name__
    if kind in ("Always", "Eventually", "Until"):
        reach = max((horizon(child, dt) for child in _children(node)), default=0.0)
        if reach > 0:
            return kind.lower(), reach
    for child in _children(node):
        found = _unbounded_ahead(child, dt)
        if found is not None:
            return found
    return None


_BINARY: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "Addition": np.add,
    "Subtraction": np.subtract,
    "Multiplication": np.multiply,
    "Division": np.divide,
    "Pow": np.power,
    "Conjunction": np.minimum,
    "Disjunction": np.maximum,
    "Implies": lambda a, b: np.maximum(-a, b),
    "Iff": lambda a, b: -np.abs(a - b),
    "Xor": lambda a, b: np.abs(a - b),
}
_UNARY: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "Abs": np.abs,
    "Sqrt": np.sqrt,
    "Exp": np.exp,
    "Neg": np.negative,
}
_TEMPORAL = {"Always", "Eventually", "Until", "TimedAlways", "TimedEventually", "TimedUntil", "Next", "StrongNext"}
_LEAVES = {"Variable", "Constant", "Predicate"}


def _supported(node: Any) -> bool:
    """Whether every node of a formula has a rule in :func:`_robustness`."""
    kind = type(node).__name__
    if kind not in _BINARY and kind not in _UNARY and kind not in _TEMPORAL and kind not in _LEAVES:
        return False
    if kind == "Variable" and getattr(node, "field", None):
        return False
    return all(_supported(child) for child in _children(node))


def _samples(node: Any, period: float) -> tuple[int, int]:
    """A timed operator's bounds in samples of ``period`` (checked whole when the formula was parsed)."""
    interval = _interval(node)
    assert interval is not None
    return round(interval[0] / period), round(interval[1] / period)


def _window(x: np.ndarray, begin: int, end: int, pad: float) -> np.ndarray:
    """(n, end - begin + 1): row i holds x[i + begin .. i + end], past the end padded with ``pad``."""
    n = len(x)
    padded = np.concatenate([x, np.full(end + 1, pad)])
    return np.lib.stride_tricks.sliding_window_view(padded[begin:], end - begin + 1)[:n]


def _robustness(node: Any, signals: Mapping[str, np.ndarray], n: int, period: float) -> np.ndarray:
    """The robustness of ``node`` at every sample (n,), as RTAMT's discrete-time offline interpreter gives it."""
    kind = type(node).__name__
    children = _children(node)

    def sub(k: int) -> np.ndarray:
        return _robustness(children[k], signals, n, period)

    if kind == "Variable":
        return signals[node.var]
    if kind == "Constant":
        return np.full(n, float(node.val))
    if kind == "Predicate":
        from rtamt.semantics.enumerations.comp_oper import StlComparisonOperator as Op

        left, right = sub(0), sub(1)
        op = node.operator.value
        if op == Op.EQ.value:
            return -np.abs(left - right)
        if op == Op.NEQ.value:
            return np.abs(left - right)
        if op in (Op.LEQ.value, Op.LESS.value):
            return right - left
        return left - right
    if kind in _UNARY:
        return _UNARY[kind](sub(0))
    if kind in _BINARY:
        return _BINARY[kind](sub(0), sub(1))
    if kind == "Always":
        return np.minimum.accumulate(sub(0)[::-1])[::-1]
    if kind == "Eventually":
        return np.maximum.accumulate(sub(0)[::-1])[::-1]
    if kind in ("Next", "StrongNext"):
        return np.concatenate([sub(0)[1:], [math.inf if kind == "Next" else -math.inf]])
    if kind == "Until":
        left, right = sub(0), sub(1)
        out = np.empty(n)
        following = -math.inf
        for i in range(n - 1, -1, -1):
            following = max(min(left[i], following), right[i])
            out[i] = following
        return out
    begin, end = _samples(node, period)
    if kind == "TimedAlways":
        return _window(sub(0), begin, end, math.inf).min(axis=1)
    if kind == "TimedEventually":
        return _window(sub(0), begin, end, -math.inf).max(axis=1)
    # TimedUntil: max over t' in [i + begin, i + end] of min(right[t'], the least left[s] for i <= s < t')
    left, right = sub(0), sub(1)
    before = np.minimum.accumulate(_window(left, 0, max(end - 1, 0), math.inf), axis=1)  # row i: left[i .. i+k]
    first = np.concatenate([np.full((n, 1), math.inf), before], axis=1)[:, begin : end + 1]  # left[i .. i+k-1]
    return np.minimum(first, _window(right, begin, end, -math.inf)).max(axis=1)
