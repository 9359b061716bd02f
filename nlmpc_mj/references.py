"""References r(t): a setpoint pose, the paper's circle (8), a figure eight, or any u_r(t), w_r(t).

Every reference gives the pose [x, y, theta] and the feed-forward input [u_r, w_r] at any time.
theta is continuous (never wrapped).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from nlmpc_mj import unicycle
from nlmpc_mj.config.expression import compile_expression
from nlmpc_mj.config.schema import (
    CircleReference,
    FigureEightReference,
    ReferenceConfig,
    SetpointReference,
    VelocityReference,
)
from nlmpc_mj.registry import Registry


class Reference(Protocol):
    """A reference trajectory."""

    def state(self, t: np.ndarray | float) -> np.ndarray:
        """Pose [x, y, theta] at time(s) t in [s]; shape t.shape + (3,)."""
        ...

    def inputs(self, t: np.ndarray | float) -> np.ndarray:
        """Feed-forward input [u_r, w_r] at time(s) t; shape t.shape + (2,)."""
        ...


@dataclass(frozen=True)
class Setpoint:
    """A constant pose; the feed-forward input is zero."""

    pose: np.ndarray

    def state(self, t: np.ndarray | float) -> np.ndarray:
        return np.broadcast_to(self.pose, (*np.shape(t), 3)).copy()

    def inputs(self, t: np.ndarray | float) -> np.ndarray:
        return np.zeros((*np.shape(t), 2))


@dataclass(frozen=True)
class Circle:
    """Constant u_r, w_r from a start pose: the exact unicycle solution, a circle."""

    start: np.ndarray
    u_r: float
    w_r: float

    def state(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        x0, y0, th0 = self.start
        th = th0 + self.w_r * t
        k = self.u_r / self.w_r
        return np.stack([x0 + k * (np.sin(th) - np.sin(th0)), y0 - k * (np.cos(th) - np.cos(th0)), th], -1)

    def inputs(self, t: np.ndarray | float) -> np.ndarray:
        return np.broadcast_to([self.u_r, self.w_r], (*np.shape(t), 2)).copy()

    @property
    def centre(self) -> np.ndarray:
        """Centre of the circle in [m]."""
        x0, y0, th0 = self.start
        k = self.u_r / self.w_r
        return np.array([x0 - k * np.sin(th0), y0 + k * np.cos(th0)])


@dataclass(frozen=True)
class Sampled:
    """A reference tabulated on a fine grid and interpolated linearly (wrapping if periodic)."""

    times: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    period: float | None = None

    def _interp(self, t: np.ndarray | float, table: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.period is not None:
            t = np.mod(t, self.period)
        cols = [np.interp(t, self.times, table[:, i]) for i in range(table.shape[1])]
        return np.stack(cols, -1)

    def state(self, t: np.ndarray | float) -> np.ndarray:
        return self._interp(t, self.states)

    def inputs(self, t: np.ndarray | float) -> np.ndarray:
        return self._interp(t, self.commands)


def figure_eight(cfg: FigureEightReference, samples: int = 20001) -> Sampled:
    """The lemniscate of Gerono x = a sin(wt), y = (a/2) sin(2wt); its heading turns 0 per lap."""
    omega = 2 * np.pi / cfg.period
    t = np.linspace(0.0, cfg.period, samples)
    a = cfg.size
    dx, dy = a * omega * np.cos(omega * t), a * omega * np.cos(2 * omega * t)
    ddx, ddy = -a * omega**2 * np.sin(omega * t), -2 * a * omega**2 * np.sin(2 * omega * t)
    speed2 = dx**2 + dy**2
    states = np.stack(
        [
            cfg.centre[0] + a * np.sin(omega * t),
            cfg.centre[1] + 0.5 * a * np.sin(2 * omega * t),
            np.unwrap(np.arctan2(dy, dx)),
        ],
        -1,
    )
    commands = np.stack([np.sqrt(speed2), (dx * ddy - dy * ddx) / speed2], -1)
    return Sampled(t, states, commands, period=cfg.period)


def from_velocity(cfg: VelocityReference, t_end: float, h: float = 1e-3) -> Sampled:
    """Integrate u_r(t), w_r(t) exactly on a grid of ``h`` [s] (midpoint input per interval)."""
    u_r, w_r = compile_expression(cfg.u_r), compile_expression(cfg.w_r)
    n = int(np.ceil(t_end / h)) + 1
    t = np.arange(n + 1) * h
    mid = t[:-1] + 0.5 * h
    held = np.stack([u_r(mid), w_r(mid)], -1)
    states = unicycle.rollout(np.array(cfg.start), held, h)
    commands = np.stack([u_r(t), w_r(t)], -1)
    return Sampled(t, states, commands)


ReferenceFactory = Callable[[Any, float], Reference]
"""``factory(config, t_end) -> Reference``, valid on [0, t_end] in [s]."""

REFERENCES: Registry[ReferenceFactory] = Registry("reference.type", "nlmpc_mj.references")
"""The references a config can name; each entry's config table is ``REFERENCE_TYPES[name]`` (schema)."""


def _setpoint(cfg: SetpointReference, t_end: float) -> Reference:
    return Setpoint(np.array(cfg.pose, dtype=float))


def _circle(cfg: CircleReference, t_end: float) -> Reference:
    w = 2 * np.pi / cfg.period * (1.0 if cfg.direction == "ccw" else -1.0)
    return Circle(np.array(cfg.start, dtype=float), 2 * np.pi * cfg.radius / cfg.period, w)


def _figure_eight(cfg: FigureEightReference, t_end: float) -> Reference:
    return figure_eight(cfg)


REFERENCES.register("setpoint", _setpoint, "a constant pose", shipped=True, config_class=SetpointReference)
REFERENCES.register("circle", _circle, "the paper's circle (8)", shipped=True, config_class=CircleReference)
REFERENCES.register(
    "figure_eight", _figure_eight, "a lemniscate of Gerono", shipped=True, config_class=FigureEightReference
)
REFERENCES.register(
    "velocity",
    from_velocity,
    "u_r(t), w_r(t) integrated from a start pose",
    shipped=True,
    config_class=VelocityReference,
)


def make_reference(cfg: ReferenceConfig, t_end: float) -> Reference:
    """Build the reference of a config, valid on [0, t_end] in [s] (and beyond, if periodic)."""
    return REFERENCES.entry(cfg.type).factory(cfg, t_end)
