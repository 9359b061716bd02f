"""Differential drive: a unicycle's (u, w) to wheel speeds and back, and the arcs that wheel rolls make.

A command (u, w) becomes wheel speeds through the nominal radius r and track b, wL = (u - b w / 2) / r and
wR = (u + b w / 2) / r. The scales s = (sL, sR, sB), true over nominal (the mismatch keys' ratios), say how
the robot's wheels differ from the nominal ones: a wheel turning by phi [rad] rolls r s phi [m], and the
chassis moves (dR + dL) / 2 along an arc and turns (dR - dL) / (b sB). The kinematic plant (the true
wheels), the odometry (:mod:`nlmpc_mj.estimation.odometry`) and the MHE's NLP
(:mod:`nlmpc_mj.controllers.mhe_nlp`) all take the robot's kinematics from here; the arcs' poses are the
unicycle's (:func:`nlmpc_mj.unicycle.arc`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from nlmpc_mj.unicycle import Ops, Pair, Pose, arc, scalar_sinc

NOMINAL_SCALES = np.ones(3)
"""(sL, sR, sB) of the nominal robot."""


def input_map(scales: np.ndarray, track: float) -> np.ndarray:
    """The 2x2 map from a commanded (u, w) to the achieved one, for a robot of scales (sL, sR, sB).

    The command becomes wheel speeds with the nominal radius r and track b, wL = (u - b w / 2) / r and
    wR = (u + b w / 2) / r; the wheels then roll r sL wL and r sR wR, so
    u' = (sR + sL) / 2 u + (sR - sL) b / 4 w and w' = (sR - sL) / (b sB) u + (sR + sL) / (2 sB) w.
    """
    s_l, s_r, s_b = (float(v) for v in scales)
    return np.array(
        [
            [(s_r + s_l) / 2, (s_r - s_l) * track / 4],
            [(s_r - s_l) / (track * s_b), (s_r + s_l) / (2 * s_b)],
        ]
    )


def wheel_increments(commands: np.ndarray, radius: float, track: float, timestep: float) -> np.ndarray:
    """Wheel-angle increments [rad] per step, shape (n, 2) (left, right), of commands (n, 2) [u, w] held
    for ``timestep`` [s] each, with the nominal radius and track: what ideal encoders read."""
    u, w = commands[:, 0], commands[:, 1]
    return np.column_stack([(u - 0.5 * track * w), (u + 0.5 * track * w)]) * (timestep / radius)


ARC_SERIES_BELOW = 0.05
"""Half-turns [rad] below which an arc's sin(a)/a is :func:`arc_sinc_series` (its error there at most
a^6 / 5040, 3.1e-12): the odometry's derivatives in a (and CasADi's, in the MHE) stay accurate down to a
straight line."""


def arc_sinc_series(a: Any) -> Any:
    """sin(a) / a to fourth order, 1 - a^2 / 6 + a^4 / 120."""
    a2 = a * a
    return 1.0 - a2 * (1.0 / 6.0 - a2 / 120.0)


ARC_SCALAR = Ops(math.sin, math.cos, scalar_sinc(arc_sinc_series, ARC_SERIES_BELOW))
"""The arcs' functions in Python floats (the odometry's); CasADi's are in :mod:`nlmpc_mj.controllers.mhe_nlp`."""


def arc_motion(left: Any, right: Any, scales: Sequence[Any], radius: Any, track: Any) -> Pair:
    """The arc of wheel rolls (left, right) [rad] on a robot of ``scales``: its length D [m] and turn T [rad],
    D = r (sL pL + sR pR) / 2 and T = r (sR pR - sL pL) / (b sB). Any backend (plain arithmetic)."""
    s_l, s_r, s_b = scales[0], scales[1], scales[2]
    return 0.5 * radius * (s_l * left + s_r * right), radius * (s_r * right - s_l * left) / (track * s_b)


def dead_reckon(
    ops: Ops, pose: Sequence[Any], sums: Iterable[Sequence[Any]], scales: Sequence[Any], radius: Any, track: Any
) -> Pose:
    """The pose after arcs of wheel sums (left, right) [rad], one arc per pair (:func:`arc_motion`), each the
    unicycle's (:func:`nlmpc_mj.unicycle.arc`)."""
    end = (pose[0], pose[1], pose[2])
    for left, right in sums:
        distance, turn = arc_motion(left, right, scales, radius, track)
        end = arc(ops, end, distance, 0.5 * turn, turn)
    return end
