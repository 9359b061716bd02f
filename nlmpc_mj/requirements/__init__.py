"""Requirements: what a run must do, as STL formulas over its signals, each with a robustness degree.

- :mod:`.signals`: the signals a formula may name, with their units, sampled on the control grid.
- :mod:`.stl`: RTAMT parses a formula once per process and evaluates its robustness at t = 0.
- :mod:`.verdict`: a run's requirements (its config's formulas, and a sweep's pass rule) evaluated, and
  whether the run passes.

See docs/requirements.md.
"""

from nlmpc_mj.requirements.signals import PLANT_SIGNALS, SIGNALS, Signal, available, run_signals
from nlmpc_mj.requirements.stl import FormulaError, Monitor, monitor
from nlmpc_mj.requirements.verdict import (
    PASS,
    Outcome,
    column,
    evaluate,
    outcome,
    pass_robustness,
    requirement_names,
)

__all__ = [
    "PASS",
    "PLANT_SIGNALS",
    "SIGNALS",
    "FormulaError",
    "Monitor",
    "Outcome",
    "Signal",
    "available",
    "column",
    "evaluate",
    "monitor",
    "outcome",
    "pass_robustness",
    "requirement_names",
    "run_signals",
]
