"""Differential-drive odometry: wheel-angle increments to pose, with the model's scale parameters, and its
derivatives (for the EKF).

The parameters are the mismatch keys' ratios, true / nominal: ``s = (sL, sR, sB)`` for the left and right
wheel radius and the track width; the robot's kinematics (what an arc of wheel rolls does) are
:mod:`nlmpc_mj.drive`'s. The increments come per plant step and are summed over runs in which the wheel
speeds are nearly constant (between command changes, :func:`pieces`); each run is one arc, exact for
constant wheel speeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nlmpc_mj.drive import ARC_SCALAR, ARC_SERIES_BELOW, arc_motion
from nlmpc_mj.unicycle import arc_and_terms


def pieces(increments: np.ndarray, splits: list[int]) -> np.ndarray:
    """Wheel increments (n, 2) summed over runs of steps: [left, right] sums (m, 2) of the runs that start at
    0 and at each of ``splits`` (offsets in (0, n), ascending)."""
    if len(increments) == 0:
        return np.zeros((0, 2))
    return np.add.reduceat(increments, [0, *splits], axis=0)


@dataclass(frozen=True)
class Motion:
    """The pose after a run of arcs, and its derivatives (for the EKF).

    Attributes:
        pose: End pose [x, y, theta].
        d_theta0: d pose / d theta at the start (x and y enter with the identity).
        d_scales: d pose / d (sL, sR, sB), shape (3, 3) (zeros unless asked for).
        d_wheels: Each arc's own d pose / d (left, right) wheel sum, shape (m, 3, 2) (for encoder noise; the
            heading error it leaves for later arcs is left out).
    """

    pose: np.ndarray
    d_theta0: np.ndarray
    d_scales: np.ndarray
    d_wheels: np.ndarray


def integrate(
    pose: np.ndarray, sums: np.ndarray, scales: np.ndarray, radius: float, track: float, derivatives: bool = False
) -> Motion:
    """Dead-reckon from ``pose`` over runs of wheel increments, each summed (m, 2) [rad] and taken as one arc
    (each wheel turning at a constant speed over its run), with scales (sL, sR, sB).

    An arc of wheel sums (pL, pR) travels D = r (sL pL + sR pR) / 2 and turns T = r (sR pR - sL pL) / (b sB);
    its chord, D sin(T/2) / (T/2), points along the heading halfway through it.
    """
    s_l, s_r, s_b = (float(v) for v in scales)
    x, y, th = (float(v) for v in pose)
    r, b_s, wheel_scales = radius, track * s_b, (s_l, s_r, s_b)
    d_scales = [[0.0] * 3 for _ in range(3)]  # d (x, y, th) / d (sL, sR, sB), accumulated
    d_wheels = []
    w_dist = (0.5 * r * s_l, 0.5 * r * s_r)  # d (distance, turn) / d (left, right) wheel sum
    w_turn = (-r * s_l / b_s, r * s_r / b_s)
    x0, y0 = x, y
    for p_l, p_r in sums.tolist():
        dist, turn = arc_motion(p_l, p_r, wheel_scales, r, track)
        a = 0.5 * turn
        end, (k, c, s) = arc_and_terms(ARC_SCALAR, (x, y, th), dist, a, turn)
        if derivatives:
            if abs(a) < ARC_SERIES_BELOW:  # d k / d turn by its series, as k (no cancellation near a = 0)
                dk = a * (a * a / 60.0 - 1.0 / 6.0)
            else:
                dk = 0.5 * (a * math.cos(a) - math.sin(a)) / (a * a)
            chord = dist * k
            d_dist = (0.5 * r * p_l, 0.5 * r * p_r, 0.0)
            d_turn = (-r * p_l / b_s, r * p_r / b_s, -turn / s_b)
            for j in range(3):
                d_mid = d_scales[2][j] + 0.5 * d_turn[j]
                d_chord = k * d_dist[j] + dist * dk * d_turn[j]
                d_scales[0][j] += d_chord * c - chord * s * d_mid
                d_scales[1][j] += d_chord * s + chord * c * d_mid
                d_scales[2][j] += d_turn[j]
            # The arc's own sensitivity to its wheel sums.
            left = k * w_dist[0] + dist * dk * w_turn[0]  # d chord / d wheel sum
            right = k * w_dist[1] + dist * dk * w_turn[1]
            d_wheels.append(
                [
                    [left * c - chord * s * 0.5 * w_turn[0], right * c - chord * s * 0.5 * w_turn[1]],
                    [left * s + chord * c * 0.5 * w_turn[0], right * s + chord * c * 0.5 * w_turn[1]],
                    list(w_turn),
                ]
            )
        x, y, th = end
    wheels = np.array(d_wheels) if d_wheels else np.zeros((0, 3, 2))
    return Motion(np.array([x, y, th]), np.array([y0 - y, x - x0, 1.0]), np.array(d_scales), wheels)
