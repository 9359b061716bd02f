"""Falsification problems whose failure set is known, for the falsification tests.

The ``still`` plug-in commands zero velocities: on the exact kinematic plant the robot stays where it starts,
so its final position error is its initial distance to the goal (the origin), sqrt(x0^2 + y0^2), and the
pass rule's robustness is ``BOUND - sqrt(x0^2 + y0^2)``: a start fails exactly outside the circle of radius
``BOUND``. ``RaisesOutside`` is the same robot whose controller raises wherever that start would fail, and
``DiesOutside`` one that kills its worker process there.
"""

from pathlib import Path

import numpy as np

PLUGIN = """
import numpy as np


class Still:
    def __init__(self, config, reference):
        self.dt = config.controller.dt

    def compute(self, t, state):
        return np.zeros(2), None


class DiesOutside(Still):
    def __init__(self, config, reference, bound=1.0):
        super().__init__(config, reference)
        self.bound = bound

    def compute(self, t, state):
        if np.hypot(state[0], state[1]) > self.bound:
            import os

            os._exit(3)  # the worker process dies under the run
        return super().compute(t, state)


class RaisesOutside(Still):
    def __init__(self, config, reference, bound=1.0):
        super().__init__(config, reference)
        self.bound = bound

    def compute(self, t, state):
        if np.hypot(state[0], state[1]) > self.bound:
            raise RuntimeError("outside the circle")
        return super().compute(t, state)
"""
BOUND = 1.15
"""The pass rule's final position error bound [m]: the radius of the passing disc."""
NOMINAL = (-0.5, 0.5, 1.0)
"""fig. 7's initial pose, the problem's nominal [m, m, rad]."""
LOW, HIGH = (-1.0, -1.0, -3.0), (1.0, 1.0, 3.0)
"""The box of initial_state [m, m, rad]: range 2 m in x and y."""
SWEEP = f"""
name = "still"
base = "paper/fig07_exponential"
seed = 1
set = {{ duration = 0.4, initial_input = [0.0, 0.0] }}
[controllers]
still = {{ "controller.type" = "still:Still" }}
raises = {{ "controller.type" = "still:RaisesOutside", "controller.params" = {{ bound = {BOUND} }} }}
dies = {{ "controller.type" = "still:DiesOutside", "controller.params" = {{ bound = {BOUND} }} }}
[pass]
final_position_error = {BOUND}
[search]
initial_state = {{ low = {list(LOW)}, high = {list(HIGH)} }}
"""


def write_problem(folder: Path, text: str = SWEEP) -> Path:
    """The still sweep file and its plug-in in ``folder``; the sweep file's path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "still.py").write_text(PLUGIN)
    path = folder / "still.toml"
    path.write_text(text)
    return path


def start(unit) -> np.ndarray:
    """The initial state [m, m, rad] of a point of the unit box."""
    return np.asarray(LOW) + np.asarray(unit) * (np.asarray(HIGH) - np.asarray(LOW))


def robustness(unit) -> float:
    """The analytic robustness of a point: BOUND minus its start's distance to the goal [m]."""
    x, y, _ = start(unit)
    return BOUND - float(np.hypot(x, y))


def nearest_distance() -> float:
    """The analytic nearest failure's distance from nominal in range units: along the ray from the goal through
    nominal to the circle, (BOUND - |nominal|) / 2 m (theta does not matter)."""
    return (BOUND - float(np.hypot(*NOMINAL[:2]))) / 2.0
