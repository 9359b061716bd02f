"""The physical plant: the MJCF two-wheel-plus-castor robot simulated in MuJoCo (no CasADi here).

The command (u, w) becomes wheel-speed targets through the controller's nominal wheel radius and
track width; the measured pose is the chassis pose, with the yaw unwrapped.
"""

from __future__ import annotations

import mujoco
import numpy as np

from nlmpc_mj import robot

TIP_LIMIT = 0.5
"""Roll or pitch in [rad] beyond which the robot counts as tipped."""
LIFT_LIMIT = 0.02
"""Chassis height above its resting height in [m] beyond which the robot has left the floor."""
_FATAL = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


def yaw_pitch_roll(quat: np.ndarray) -> tuple[float, float, float]:
    """Z-Y-X Euler angles in [rad] of a unit quaternion [w, x, y, z]."""
    w, x, y, z = quat
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return float(yaw), float(pitch), float(roll)


class MujocoPlant:
    """The MJCF robot, stepped at its own timestep with the command held.

    Args:
        timestep: Physics timestep in [s].
        initial_state: [x, y, theta] at t = 0.
    """

    def __init__(self, timestep: float, initial_state: tuple[float, float, float]) -> None:
        self.model = mujoco.MjModel.from_xml_path(str(robot.SCENE))
        self.model.opt.timestep = timestep
        # A blow-up must end the run, never be silently reset.
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
        self.data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key("home").id)
        x, y, th = initial_state
        self.data.qpos[:3] = [x, y, self.data.qpos[2]]
        self.data.qpos[3:7] = [np.cos(th / 2), 0.0, 0.0, np.sin(th / 2)]
        mujoco.mj_forward(self.model, self.data)
        self.timestep = float(timestep)
        self.failure: str | None = None
        self._rest_height = float(self.data.qpos[2])
        self._yaw = float(th)
        self._chassis = self.model.body("chassis").id
        self._max_tilt = 0.0

    def apply(self, command: np.ndarray) -> None:
        left, right = robot.wheel_speeds(float(command[0]), float(command[1]))
        self.data.ctrl[:] = [left, right]

    def advance(self, steps: int) -> np.ndarray:
        poses = np.empty((steps, 3))
        for i in range(steps):
            mujoco.mj_step(self.model, self.data)
            yaw, pitch, roll = yaw_pitch_roll(self.data.qpos[3:7])
            self.failure = self._check(pitch, roll)
            if self.failure is not None:
                return poses[:i]
            poses[i] = self._unwrapped(yaw)
        return poses

    def pose(self) -> np.ndarray:
        return self._unwrapped(yaw_pitch_roll(self.data.qpos[3:7])[0])

    def _unwrapped(self, yaw: float) -> np.ndarray:
        # Unwrap: take the 2 pi branch nearest the last yaw (steps are far below pi apart).
        self._yaw += float(np.angle(np.exp(1j * (yaw - self._yaw))))
        return np.array([self.data.qpos[0], self.data.qpos[1], self._yaw])

    def measure(self) -> np.ndarray:
        return self.pose()

    def metrics(self) -> dict[str, object]:
        return {"max_tilt": self._max_tilt, "physics_warnings": self._warnings()}

    def _warnings(self) -> dict[str, int]:
        return {
            mujoco.mjtWarning(i).name: int(self.data.warning[i].number)
            for i in range(len(self.data.warning))
            if self.data.warning[i].number
        }

    def _check(self, pitch: float, roll: float) -> str | None:
        for w in _FATAL:
            if self.data.warning[w].number:
                return f"physics warning {w.name}"
        if not np.all(np.isfinite(self.data.qpos)):
            return "non-finite state"
        self._max_tilt = max(self._max_tilt, abs(pitch), abs(roll))
        if self._max_tilt > TIP_LIMIT:
            return "tipped"
        if self.data.qpos[2] - self._rest_height > LIFT_LIMIT:
            return "left the floor"
        return None
