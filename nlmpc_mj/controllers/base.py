"""The controller interface, the record each MPC solve returns, and the check of what ``compute`` returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from nlmpc_mj.errors import NlmpcMjError

ITERATION_LIMIT = "Maximum_Iterations_Exceeded"
"""The status of a solve stopped at max_iter (sqpmethod's and IPOPT's), which the NLMPC's ``accept_suboptimal``
may use: such a solve is a success then, and counted apart among the run's solver warnings."""


@dataclass(frozen=True)
class SolveRecord:
    """What one MPC solve did.

    Attributes:
        success: The solver reported an optimal (or acceptable) point.
        status: The solver's own return status.
        iterations: Iterations the solver took.
        solve_time: Wall time of the solve in [s].
        cost: Objective value at the returned point.
        predicted_states: x(k|k) .. x(k+p|k), shape (p + 1, 3).
        predicted_inputs: u(k+1) .. u(k+p), shape (p, 2) (held after m).
        fallback: The applied input came from the last successful plan, not this solve.
    """

    success: bool
    status: str
    iterations: int
    solve_time: float
    cost: float
    predicted_states: np.ndarray
    predicted_inputs: np.ndarray
    fallback: bool = False


class Controller(Protocol):
    """A sampled controller: called every ``dt`` with the measured state, returns the input to hold."""

    dt: float

    def compute(self, t: float, state: np.ndarray) -> tuple[np.ndarray, SolveRecord | None]:
        """The input [u, w] to apply from time ``t`` [s], and the solve record (None for feedback laws).

        The closed loop checks the result (:func:`check_output`) at every sample: a pair, the input of shape
        (2,) and finite, the record a :class:`SolveRecord` or None.
        """
        ...


BOUND_TOLERANCE = 1e-6
"""Relative round-off [-] by which an input may pass its bound and still count as within it (an NLP solver's
solution lies on a bound up to about 1e-15)."""


def outside_bounds(commands: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Which entries of ``commands`` (..., 2) lie outside [lower, upper] by more than :data:`BOUND_TOLERANCE`
    (relative to the upper bound's size, at least 1)."""
    tol = BOUND_TOLERANCE * np.maximum(1.0, np.abs(upper))
    return (commands < lower - tol) | (commands > upper + tol)


class ControllerOutputError(NlmpcMjError):
    """A controller's ``compute`` returned something the closed loop cannot apply (the message says what)."""


@dataclass(frozen=True)
class CheckedOutput:
    """A ``compute`` result that passed :func:`check_output`.

    Attributes:
        command: The input [u, w] to hold [m/s, rad/s], shape (2,), finite (clipped if ``clipped``).
        record: The solve record, or None.
        clipped: The input left the bounds and was clipped to them.
    """

    command: np.ndarray
    record: SolveRecord | None
    clipped: bool


def check_output(output: object, lower: np.ndarray, upper: np.ndarray, clip: bool) -> CheckedOutput:
    """Check what ``compute`` returned: a pair (input, record), the input of shape (2,) and finite, the record
    a :class:`SolveRecord` or None; with ``clip``, an input outside the bounds (:func:`outside_bounds`) is
    clipped to them.

    Args:
        output: What ``compute(t, state)`` returned.
        lower, upper: The input bounds [m/s, rad/s].
        clip: Clip an input outside the bounds (else it is applied as it is, and counted by the metrics).

    Raises:
        ControllerOutputError: With what was wrong, e.g. ``the input has shape (3,), expected (2,) [u, w]``.
    """
    if not isinstance(output, tuple | list) or len(output) != 2:
        raise ControllerOutputError(f"returned {_describe(output)}, expected a pair (input [u, w], record or None)")
    raw, record = output
    try:
        command = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise ControllerOutputError(f"the input is {_describe(raw)}, expected an array [u, w] of numbers") from None
    if command.shape != (2,):
        raise ControllerOutputError(f"the input has shape {command.shape}, expected (2,) [u, w]")
    if not np.all(np.isfinite(command)):
        raise ControllerOutputError(f"the input is not finite: {command.tolist()}")
    if record is not None and not isinstance(record, SolveRecord):
        raise ControllerOutputError(f"the record is {_describe(record)}, expected a nlmpc_mj.SolveRecord or None")
    clipped = clip and bool(np.any(outside_bounds(command, lower, upper)))
    if clipped:
        command = np.clip(command, lower, upper)
    return CheckedOutput(command, record, clipped)


def _describe(value: object) -> str:
    """``a dict``, ``a float (0.5)``: a value's type, and the value where it is short."""
    name = type(value).__name__
    article = "an" if name[:1].lower() in "aeiou" else "a"
    text = repr(value)
    return f"{article} {name} ({text})" if len(text) <= 40 and "\n" not in text else f"{article} {name}"
