"""The controller interface and the record each MPC solve returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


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
        """The input [u, w] to apply from time ``t`` [s], and the solve record (None for feedback laws)."""
        ...
