"""The ideal plant: the exact kinematic unicycle with a zero-order hold on the inputs."""

from __future__ import annotations

import numpy as np

from nlmpc_mj import unicycle
from nlmpc_mj.config import ExperimentConfig
from nlmpc_mj.plants.sensor import Sensor


class KinematicPlant:
    """Integrates x' = u cos th, y' = u sin th, th' = w exactly; measures through the sensor.

    Args:
        cfg: The resolved config: plant timestep, initial state, and the sensor mismatch (noise, delay).
    """

    def __init__(self, cfg: ExperimentConfig) -> None:
        mis = cfg.plant.mismatch
        self.timestep = float(cfg.plant.timestep)
        self.failure: str | None = None
        self._pose = np.array(cfg.initial_state, dtype=float)
        self._command = np.zeros(2)
        self._last_steps = 0
        self.sensor = Sensor(mis.sensor_noise_std, mis.measurement_delay, self.timestep, cfg.seed, self._pose)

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
        self._last_steps = len(poses)
        if len(poses):
            self._pose = poses[-1].copy()
        self.sensor.record(poses)
        return poses

    def snapshot(self, stride: int) -> dict[str, np.ndarray]:
        """Every ``stride``-th step of the last advance(): "index" and the held "command"."""
        index = np.arange(stride - 1, self._last_steps, stride)
        return {"index": index, "command": np.tile(self._command, (len(index), 1))}

    def telemetry(self, snapshot: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The ideal plant achieves its command exactly."""
        return {"achieved": snapshot["command"]}

    def pose(self) -> np.ndarray:
        return self._pose.copy()

    def measure(self) -> np.ndarray:
        return self.sensor.measure()

    def metrics(self) -> dict[str, object]:
        return {}
