"""The unicycle x' = u cos th, y' = u sin th, th' = w and its dynamic input extension, written once.

Every model below is written over the components of its vectors and the functions of an :class:`Ops` (sin,
cos and a sin(a)/a regular at a = 0), so that one definition evaluates in NumPy (:data:`NUMPY`, arrays of any
batch shape), in Python floats (:data:`SCALAR`) and in CasADi (:mod:`nlmpc_mj.controllers.dynamics`, the only
place that imports CasADi: this module must not, since the plants use it). The NumPy face (:func:`exact_step`,
:func:`velocity`, :func:`rollout`) is at the end.

State [x, y, theta] in [m, m, rad]; input [u, w] in [m/s, rad/s]. theta is never wrapped. The dynamic
extension adds the velocities to the state and takes the accelerations [a, alpha] in [m/s^2, rad/s^2].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

Pose = tuple[Any, Any, Any]
"""(x, y, theta): each component a float, a NumPy array (one batch shape for all) or a CasADi expression."""
Pair = tuple[Any, Any]
"""(u, w), (a, alpha) or two wheels' values, componentwise as :data:`Pose`."""


@dataclass(frozen=True)
class Ops:
    """The functions a backend evaluates the model with.

    Attributes:
        sin: The sine.
        cos: The cosine.
        sinc: sin(a) / a, equal to 1 at a = 0, with finite derivatives there where the backend differentiates.
    """

    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    sinc: Callable[[Any], Any]


SERIES_BELOW = 1e-4
"""Half-turns |w h / 2| [rad] below which the exact step's sinc is its series :func:`sinc_series` (in floats
and CasADi; NumPy's np.sinc needs none): its error there, a^4 / 120, is below 1e-18."""


def sinc_series(a: Any) -> Any:
    """sin(a) / a to second order, 1 - a^2 / 6."""
    return 1.0 - a * a / 6.0


def scalar_sinc(series: Callable[[float], float], below: float) -> Callable[[float], float]:
    """sin(a) / a of a float: ``series(a)`` where |a| < ``below``, else the quotient."""

    def sinc(a: float) -> float:
        return series(a) if abs(a) < below else math.sin(a) / a

    return sinc


def sinc(a: np.ndarray | float) -> np.ndarray:
    """sin(a)/a, equal to 1 at a = 0 (unnormalised sinc), in NumPy."""
    return np.sinc(np.asarray(a, dtype=float) / np.pi)


NUMPY = Ops(np.sin, np.cos, sinc)
SCALAR = Ops(math.sin, math.cos, scalar_sinc(sinc_series, SERIES_BELOW))

QUADRATURE_NODES = 5
"""Gauss-Legendre nodes of the dynamic model's exact step: the heading and velocities are exact, the
position is the quadrature of u(t) [cos, sin] theta(t) (exact for polynomials of degree 9). At dt = 0.2 s
within the paper's bounds it is within 1e-10 m of an ODE solver (tests/controllers/test_dynamic_model.py);
RK4 with 4 substeps is within 3e-6 m."""


def rate(ops: Ops, pose: Sequence[Any], velocity: Sequence[Any]) -> Pose:
    """The right-hand side (u cos th, u sin th, w)."""
    return (velocity[0] * ops.cos(pose[2]), velocity[0] * ops.sin(pose[2]), velocity[1])


def arc_and_terms(
    ops: Ops, pose: Sequence[Any], distance: Any, half: Any, turn: Any, *, shared_midpoint: bool = True
) -> tuple[Pose, tuple[Any, Any, Any]]:
    """The pose after an arc of length ``distance`` [m] turning by ``turn`` [rad], and its terms
    (sinc(turn / 2), and the cosine and sine of the heading halfway, theta + turn / 2), for a caller that
    differentiates by hand: the chord, distance sinc(turn / 2), points along the heading halfway.

    The numbers are the same however the arc's inputs are formed, but CasADi differentiates its graph as
    written, and a solver's derivatives, compiled code and round-off follow the graph. So each caller keeps
    the graph its results were computed with: ``half`` is given beside ``turn`` (w h / 2 of a held input,
    T / 2 of the wheels' turn), and ``shared_midpoint`` says whether the halfway heading is one expression
    (the odometry's) or one for the cosine and one for the sine (the held step's).
    """
    mid = pose[2] + half
    k, c, s = ops.sinc(half), ops.cos(mid), ops.sin(mid if shared_midpoint else pose[2] + half)
    d = distance * k
    return (pose[0] + d * c, pose[1] + d * s, pose[2] + turn), (k, c, s)


def arc(ops: Ops, pose: Sequence[Any], distance: Any, half: Any, turn: Any, *, shared_midpoint: bool = True) -> Pose:
    """:func:`arc_and_terms`' pose."""
    return arc_and_terms(ops, pose, distance, half, turn, shared_midpoint=shared_midpoint)[0]


def held_step(ops: Ops, pose: Sequence[Any], velocity: Sequence[Any], h: Any) -> Pose:
    """The exact pose after ``h`` [s] with the velocity held (zero-order hold): the arc of length u h turning
    by w h, x+ = x + u h sinc(w h / 2) cos(th + w h / 2) (and sin for y), regular at w = 0."""
    half = 0.5 * velocity[1] * h
    return arc(ops, pose, velocity[0] * h, half, 2 * half, shared_midpoint=False)


def rk4(field: Callable[[tuple[Any, ...]], tuple[Any, ...]], z: Sequence[Any], h: float, substeps: int) -> tuple:
    """Classic RK4 of z' = field(z) with ``substeps`` equal substeps over ``h`` [s], componentwise."""
    dt = h / substeps
    z = tuple(z)
    for _ in range(substeps):
        k1 = field(z)
        k2 = field(tuple(zi + 0.5 * dt * ki for zi, ki in zip(z, k1, strict=True)))
        k3 = field(tuple(zi + 0.5 * dt * ki for zi, ki in zip(z, k2, strict=True)))
        k4 = field(tuple(zi + dt * ki for zi, ki in zip(z, k3, strict=True)))
        z = tuple(zi + dt / 6.0 * (a + 2 * b + 2 * c + d) for zi, a, b, c, d in zip(z, k1, k2, k3, k4, strict=True))
    return z


def rk4_step(ops: Ops, pose: Sequence[Any], velocity: Sequence[Any], h: float, substeps: int) -> Pose:
    """:func:`held_step` by RK4 with ``substeps`` substeps."""
    x, y, theta = rk4(lambda z: rate(ops, z, velocity), pose, h, substeps)
    return (x, y, theta)


def ramp_exact(ops: Ops, pose: Sequence[Any], velocity: Sequence[Any], accel: Sequence[Any], h: float) -> Pose:
    """The pose after ``h`` [s] with velocities velocity + accel t [m/s, rad/s] (the dynamic model's step): the
    heading exact, the position by :data:`QUADRATURE_NODES`-point Gauss-Legendre quadrature."""
    nodes, weights = np.polynomial.legendre.leggauss(QUADRATURE_NODES)
    x, y = pose[0], pose[1]
    for node, weight in zip(nodes, weights, strict=True):
        t = 0.5 * h * (node + 1.0)
        speed = velocity[0] + accel[0] * t
        heading = pose[2] + velocity[1] * t + 0.5 * accel[1] * t**2
        x = x + 0.5 * h * weight * speed * ops.cos(heading)
        y = y + 0.5 * h * weight * speed * ops.sin(heading)
    return (x, y, pose[2] + velocity[1] * h + 0.5 * accel[1] * h**2)


def ramp_rk4(
    ops: Ops, pose: Sequence[Any], velocity: Sequence[Any], accel: Sequence[Any], h: float, substeps: int
) -> Pose:
    """:func:`ramp_exact` by RK4 on the five states (exact in the velocities, which are linear)."""

    def field(z: tuple[Any, ...]) -> tuple[Any, ...]:
        return (*rate(ops, z[:3], z[3:]), accel[0], accel[1])

    x, y, theta, _, _ = rk4(field, (*pose[:3], velocity[0], velocity[1]), h, substeps)
    return (x, y, theta)


def exact_step(state: np.ndarray, command: np.ndarray, h: float | np.ndarray) -> np.ndarray:
    """:func:`held_step` in NumPy: the exact solution after ``h`` [s] with the input held constant.

    Args:
        state: [x, y, theta], shape (3,) or (N, 3).
        command: [u, w], shape (2,) or (N, 2).
        h: Time step in [s], or one per row, shape (N,).
    """
    state = np.asarray(state, dtype=float)
    command = np.asarray(command, dtype=float)
    return np.stack(held_step(NUMPY, _columns(state), _columns(command), h), axis=-1)


def velocity(state: np.ndarray, command: np.ndarray) -> np.ndarray:
    """The right-hand side [u cos th, u sin th, w] in NumPy."""
    return np.stack(rate(NUMPY, _columns(state), _columns(command)), axis=-1)


def exact_step_scalar(state: np.ndarray, command: np.ndarray, h: float) -> np.ndarray:
    """:func:`exact_step` of one state in Python floats (cheaper than NumPy's for a single pose)."""
    pose = [float(v) for v in state]
    return np.array(held_step(SCALAR, pose, (float(command[0]), float(command[1])), h))


def _columns(a: np.ndarray) -> tuple[np.ndarray, ...]:
    """The components of a vector, or of each row of a batch: a[..., 0], a[..., 1], ..."""
    return tuple(a[..., i] for i in range(a.shape[-1]))


def rollout(state: np.ndarray, commands: np.ndarray, h: float) -> np.ndarray:
    """States [x0, x1, ..., xN] for N held commands of ``h`` [s] each, shape (N + 1, 3)."""
    out = [np.asarray(state, dtype=float)]
    for command in np.asarray(commands, dtype=float):
        out.append(exact_step(out[-1], command, h))
    return np.array(out)
