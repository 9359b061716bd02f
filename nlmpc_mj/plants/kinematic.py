"""The ideal plant: the exact kinematic unicycle with a zero-order hold on the inputs."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from nlmpc_mj import robot, unicycle
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.drive import input_map, wheel_increments
from nlmpc_mj.plants.base import PlantMetrics, decimate
from nlmpc_mj.plants.sensor import Encoders, Sensor

if TYPE_CHECKING:
    import mujoco


class KinematicPlant:
    """Integrates x' = u cos th, y' = u sin th, th' = w exactly; measures through the sensor.

    The wheel-radius and track-width mismatch act exactly: a command turns into wheel speeds through the
    robot's nominal radius and track, and the true wheels roll them into (u, w) through
    :func:`nlmpc_mj.drive.input_map`. The encoders read those wheel speeds, with
    ``encoder_noise_std`` per step.

    Args:
        cfg: The resolved config: plant timestep, initial state, the sensor mismatch (noise, delay), and the
            wheel and track scales.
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
        self._robot = cfg.plant.robot
        self._scales = np.array([mis.wheel_radius_left_scale, mis.wheel_radius_right_scale, mis.track_width_scale])
        self._map: np.ndarray | None = None
        if not np.array_equal(self._scales, np.ones(3)):
            self._map = input_map(self._scales, robot.describe(self._robot).track_width)
        self._achieved = np.zeros(2)
        self._encoders = Encoders(mis.encoder_noise_std, self.timestep, cfg.seed)
        self._held: list[tuple[int, np.ndarray]] = []  # (steps, command) since the last odometry() call

    def apply(self, command: np.ndarray) -> None:
        self._command = np.asarray(command, dtype=float).copy()
        self._achieved = self._command if self._map is None else self._map @ self._command

    def advance(self, steps: int) -> np.ndarray:
        # Held inputs make the exact solution closed-form at every intermediate time.
        times = self.timestep * np.arange(1, steps + 1)
        poses = unicycle.exact_step(
            np.broadcast_to(self._pose, (steps, 3)), np.broadcast_to(self._achieved, (steps, 2)), times
        )
        if not np.all(np.isfinite(poses)):
            self.failure = "non-finite state"
            poses = poses[: np.argmin(np.all(np.isfinite(poses), axis=1))]
        if self.keep_snapshots:
            self._since_snapshot.append((len(poses), self._command.copy()))
        if len(poses):
            self._pose = poses[-1].copy()
            self._held.append((len(poses), self._command.copy()))
        self.sensor.record(poses)
        return poses

    def odometry(self) -> np.ndarray:
        """The encoders' wheel-angle increments [rad] of each step since the last call, (n, 2) (left, right):
        the commanded wheel speeds, which the ideal plant's wheels turn at exactly, with the encoder noise."""
        held, self._held = self._held, []
        if not held:
            return np.zeros((0, 2))
        desc = robot.describe(self._robot)
        commands = np.concatenate([np.broadcast_to(c, (n, 2)) for n, c in held])
        return self._encoders.read(wheel_increments(commands, desc.wheel_radius, desc.track_width, self.timestep))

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
        """The ideal plant achieves its command exactly (through the true wheels' scales)."""
        command = snapshot["command"]
        return {"achieved": command if self._map is None else command @ self._map.T}

    def pose(self) -> np.ndarray:
        return self._pose.copy()

    def measure(self) -> np.ndarray:
        return self.sensor.measure()

    def metrics(self) -> PlantMetrics:
        """The robot whose nominal wheel radius and track the encoders and the scale mismatch use."""
        return {"robot": robot.describe(self._robot).as_dict()}
