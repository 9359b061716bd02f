"""The ideal plant: the exact kinematic unicycle with a zero-order hold on the inputs."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from nlmpc_mj import unicycle
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.plants.base import PlantMetrics, decimate
from nlmpc_mj.plants.sensor import Sensor

if TYPE_CHECKING:
    import mujoco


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
        self.keep_snapshots = False
        self.model: mujoco.MjModel | None = None
        self.step_time: float | None = None
        """None: the exact solution has no simulator stepping to time."""
        self._since_snapshot: list[tuple[int, np.ndarray]] = []
        self._snapshot_steps = 0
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
        if self.keep_snapshots:
            self._since_snapshot.append((len(poses), self._command.copy()))
        if len(poses):
            self._pose = poses[-1].copy()
        self.sensor.record(poses)
        return poses

    def snapshot(self, stride: int) -> dict[str, np.ndarray]:
        """Every ``stride``-th step (over the whole run) since the last snapshot: "index" and "command"."""
        chunks, self._since_snapshot = self._since_snapshot, []
        if not chunks:
            return {"index": np.zeros(0, dtype=int)}
        command = np.concatenate([np.broadcast_to(c, (n, 2)) for n, c in chunks])
        index = decimate(self._snapshot_steps, len(command), stride)
        self._snapshot_steps += len(command)
        return {"index": index, "command": command[index]}

    def telemetry(self, snapshot: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The ideal plant achieves its command exactly."""
        return {"achieved": snapshot["command"]}

    def pose(self) -> np.ndarray:
        return self._pose.copy()

    def measure(self) -> np.ndarray:
        return self.sensor.measure()

    def metrics(self) -> PlantMetrics:
        return {}
