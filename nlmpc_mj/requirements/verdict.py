"""A run's requirements evaluated: each one's robustness and whether it is satisfied, and whether the run passes.

Two kinds of requirement:

- the config's formulas (``[requirements]``, :mod:`.stl`), evaluated at the end of every run into
  metrics.json's ``requirements``;
- a sweep's pass rule (``[pass]``), the requirement named ``pass``: the run completed (no tipping, no physics
  or controller failure) with its final position error within the bound. Its robustness is the bound minus
  the final position error, and minus infinity for a run that did not complete.

A requirement is satisfied when its robustness is >= 0 (the pass rule: by its own test, the same at the
bound). A run passes when it completed and every requirement is satisfied.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from nlmpc_mj.requirements.stl import monitor

__all__ = [
    "PASS",
    "Outcome",
    "column",
    "evaluate",
    "outcome",
    "pass_robustness",
    "requirement_names",
    "requirements_line",
]

PASS = "pass"
"""The name of a sweep's pass rule among its requirements."""


def column(name: str) -> str:
    """results.csv's column of a requirement's robustness."""
    return f"robustness.{name}"


def requirement_names(formulas: Iterable[str], pass_rule: bool) -> list[str]:
    """The requirements of a run, in results.csv's order: the pass rule (if it applies) first, then the
    formulas' names in the order given."""
    return ([PASS] if pass_rule else []) + [n for n in formulas if n != PASS]


def evaluate(
    formulas: Mapping[str, str], known: tuple[str, ...], dt: float, samples: Mapping[str, np.ndarray]
) -> dict[str, dict[str, Any]]:
    """Each formula's robustness on a run's signals: metrics.json's ``requirements``.

    Args:
        formulas: The requirements by name (checked when the config was loaded).
        known: The signals of the run's plant (:func:`.signals.available`).
        dt: The monitor period in [s] (:func:`.signals.monitor_period`).
        samples: The run's signals on the control grid (:func:`.signals.run_signals`).

    Returns:
        By name: ``robustness`` (a float, in the unit of the formula's predicates; None where it is NaN, e.g. the
        square root of a negative signal) and ``satisfied`` (robustness >= 0).
    """
    out: dict[str, dict[str, Any]] = {}
    for name, formula in formulas.items():
        value = monitor(formula, known, dt).robustness(samples)
        if math.isnan(value):  # e.g. sqrt of a negative signal: no margin to report, and not satisfied
            out[name] = {"robustness": None, "satisfied": False}
        else:
            out[name] = {"robustness": value, "satisfied": bool(value >= 0)}
    return out


def pass_robustness(metrics: Mapping[str, Any], bound: float) -> float:
    """The pass rule's robustness: ``bound`` [m] minus the final position error of a completed run, else -inf."""
    error = metrics.get("final_position_error")
    done = metrics.get("status") == "completed" and not metrics.get("tipped", False)
    if not done or error is None or not math.isfinite(error):
        return -math.inf
    return float(bound - error)


@dataclass(frozen=True)
class Outcome:
    """A trial's verdict.

    Attributes:
        passed: The run completed and every requirement is satisfied.
        robustness: Each requirement's robustness by name (the pass rule's first, if it applies).
    """

    passed: bool
    robustness: dict[str, float]

    def lowest(self) -> float:
        """The smallest robustness over the requirements (negative: some requirement fails); +inf without any."""
        return min(self.robustness.values(), default=math.inf)


def outcome(metrics: Mapping[str, Any], bound: float | None) -> Outcome:
    """The verdict of a run's metrics (metrics.json's content) under a sweep's pass rule (``bound`` [m], None
    where it does not apply) and the run's own requirements (``metrics["requirements"]``)."""
    robustness: dict[str, float] = {}
    satisfied = []
    if bound is not None:
        robustness[PASS] = pass_robustness(metrics, bound)
        error = metrics.get("final_position_error")
        # the rule's own test, as before requirements existed (the same verdict at the bound)
        satisfied.append(error is not None and math.isfinite(error) and error <= bound)
    for name, entry in (metrics.get("requirements") or {}).items():
        value = entry["robustness"]
        robustness[name] = -math.inf if value is None else float(value)
        satisfied.append(bool(entry["satisfied"]))
    completed = metrics.get("status") == "completed" and not metrics.get("tipped", False)
    return Outcome(passed=completed and all(satisfied), robustness=robustness)


def requirements_line(results: Mapping[str, Mapping[str, Any]]) -> str:
    """One line on a run's requirements, e.g. "requirements: 1 of 2 satisfied: reach +0.0496, settle -0.012 (fails)"."""
    held = sum(1 for r in results.values() if r["satisfied"])
    parts = [f"{name} {r['robustness']:+.3g}" + ("" if r["satisfied"] else " (fails)") for name, r in results.items()]
    return f"requirements: {held} of {len(results)} satisfied: {', '.join(parts)}"
