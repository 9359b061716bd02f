"""The kinematic unicycle x' = u cos th, y' = u sin th, th' = w, in NumPy (no CasADi).

State [x, y, theta] in [m, m, rad]; input [u, w] in [m/s, rad/s]. theta is never wrapped.
"""

from __future__ import annotations

import numpy as np


def sinc(a: np.ndarray | float) -> np.ndarray:
    """sin(a)/a, equal to 1 at a = 0 (unnormalised sinc)."""
    return np.sinc(np.asarray(a, dtype=float) / np.pi)


def exact_step(state: np.ndarray, command: np.ndarray, h: float | np.ndarray) -> np.ndarray:
    """Exact solution after ``h`` [s] with the input held constant (zero-order hold).

    Uses x+ = x + u h sinc(w h / 2) cos(th + w h / 2), which is regular at w = 0.

    Args:
        state: [x, y, theta], shape (3,) or (N, 3).
        command: [u, w], shape (2,) or (N, 2).
        h: Time step in [s], or one per row, shape (N,).
    """
    state = np.asarray(state, dtype=float)
    command = np.asarray(command, dtype=float)
    theta = state[..., 2]
    u, w = command[..., 0], command[..., 1]
    half = 0.5 * w * h
    d = u * h * sinc(half)
    return np.stack(
        [state[..., 0] + d * np.cos(theta + half), state[..., 1] + d * np.sin(theta + half), theta + 2 * half],
        axis=-1,
    )


def velocity(state: np.ndarray, command: np.ndarray) -> np.ndarray:
    """The right-hand side [u cos th, u sin th, w]."""
    theta = state[..., 2]
    return np.stack([command[..., 0] * np.cos(theta), command[..., 0] * np.sin(theta), command[..., 1]], axis=-1)


def rollout(state: np.ndarray, commands: np.ndarray, h: float) -> np.ndarray:
    """States [x0, x1, ..., xN] for N held commands of ``h`` [s] each, shape (N + 1, 3)."""
    out = [np.asarray(state, dtype=float)]
    for command in np.asarray(commands, dtype=float):
        out.append(exact_step(out[-1], command, h))
    return np.array(out)
