"""The last successful input plan: warm starts (shifted) and the fallback when a solve fails."""

from __future__ import annotations

import numpy as np


class PlanBuffer:
    """Holds u(k+1) .. u(k+m) of the last successful solve and how many samples it has been used.

    Args:
        control_horizon: m, the plan's length in samples.
        initial_input: u(k) before the first sample, used as the first guess.
    """

    def __init__(self, control_horizon: int, initial_input: np.ndarray) -> None:
        # The initial input seeds the first warm start, but it is not a solved plan: until a solve
        # succeeds, a failure commands zero velocity.
        self.plan = np.tile(np.asarray(initial_input, dtype=float), (control_horizon, 1))
        self.used = control_horizon
        self.failures = 0

    def accept(self, plan: np.ndarray) -> np.ndarray:
        """Store a successful plan (shape (m, 2)) and return its first input."""
        self.plan = np.array(plan, dtype=float)
        self.used = 0
        return self.plan[0].copy()

    def fallback(self) -> np.ndarray:
        """The next input of the last successful plan; zero velocity once the plan is used up."""
        self.failures += 1
        self.used += 1
        if self.used < len(self.plan):
            return self.plan[self.used].copy()
        return np.zeros(2)

    def shifted(self) -> np.ndarray:
        """The warm start for the next solve: the plan shifted by the samples used, last input held."""
        start = min(self.used + 1, len(self.plan)) if self.used < len(self.plan) else 0
        rest = self.plan[start:]
        pad = np.repeat(self.plan[-1:], len(self.plan) - len(rest), axis=0)
        return np.concatenate([rest, pad]) if len(rest) else pad
