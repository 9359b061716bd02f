"""The ideal plant: the exact kinematic unicycle with a zero-order hold on the inputs."""

from __future__ import annotations

import numpy as np

from nlmpc_mj import unicycle


class KinematicPlant:
    """Integrates x' = u cos th, y' = u sin th, th' = w exactly; measurement is the true pose.

    Args:
        timestep: Step at which poses are reported, in [s].
        initial_state: [x, y, theta] at t = 0.
    """

    def __init__(self, timestep: float, initial_state: tuple[float, float, float]) -> None:
        self.timestep = float(timestep)
        self.failure: str | None = None
        self._pose = np.array(initial_state, dtype=float)
        self._command = np.zeros(2)

    def apply(self, command: np.ndarray) -> None:
        self._command = np.asarray(command, dtype=float).copy()

    def advance(self, steps: int) -> np.ndarray:
        # Held inputs make the exact solution closed-form at every intermediate time.
        times = self.timestep * np.arange(1, steps + 1)
        poses = unicycle.exact_step(
            np.broadcast_to(self._pose, (steps, 3)), np.broadcast_to(self._command, (steps, 2)), times
        )
        if not np.all(np.isfinite(poses)):
            self.failure = "non-finite state"
            poses = poses[: np.argmin(np.all(np.isfinite(poses), axis=1))]
        if len(poses):
            self._pose = poses[-1].copy()
        return poses

    def pose(self) -> np.ndarray:
        return self._pose.copy()

    def measure(self) -> np.ndarray:
        return self._pose.copy()

    def metrics(self) -> dict[str, object]:
        return {}
