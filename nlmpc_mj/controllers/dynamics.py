"""The prediction models as CasADi SX expressions: the unicycle and its dynamic input extension.

The models are :mod:`nlmpc_mj.unicycle`'s, the one definition, evaluated with CasADi's functions
(:data:`CASADI`); this module only builds the Functions.

The kinematic model's state is the pose (x, y, theta) and its input the velocities (u, w), held over each
sample: exact and RK4 discretisations. The dynamic model (``controller.model = "dynamic"``) adds the
velocities to the state, (x, y, theta, u, w), and takes the accelerations (a, alpha) as input, held over
each sample, so that the velocities ramp linearly within it.

Either may act through an input map M (2x2): the robot's velocities are M @ (u, w) of the commanded ones
(:func:`nlmpc_mj.drive.input_map`), the prediction model of online adaptation. Without it, M is the identity.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

from nlmpc_mj import unicycle
from nlmpc_mj.config.schema import Discretisation, PredictionModel


def casadi_sinc(series: Callable[[ca.SX], ca.SX], below: float) -> Callable[[ca.SX], ca.SX]:
    """sin(a) / a of a CasADi expression: ``series(a)`` where |a| < ``below``, else the quotient."""

    def sinc(a: ca.SX) -> ca.SX:
        small = ca.fabs(a) < below
        # Guard the division so that neither branch of if_else produces NaN (CasADi evaluates both), nor its
        # derivative.
        safe = ca.if_else(small, 1.0, a)
        return ca.if_else(small, series(a), ca.sin(safe) / safe)

    return sinc


CASADI = unicycle.Ops(ca.sin, ca.cos, casadi_sinc(unicycle.sinc_series, unicycle.SERIES_BELOW))
"""The unicycle's functions in CasADi (:mod:`nlmpc_mj.unicycle` is written over them)."""


def _parts(v: ca.SX, n: int) -> tuple[ca.SX, ...]:
    return tuple(v[i] for i in range(n))


def _vector(parts: tuple[ca.SX, ...]) -> ca.SX:
    return ca.vertcat(*parts)  # typed parts: vertcat's stubs give Sparsity for a starred call of Any


def exact_step(x: ca.SX, u: ca.SX, h: float) -> ca.SX:
    """The exact solution after ``h`` [s] with the input held; regular at w = 0."""
    return _vector(unicycle.held_step(CASADI, _parts(x, 3), _parts(u, 2), h))


def rk4_step(x: ca.SX, u: ca.SX, h: float, substeps: int) -> ca.SX:
    """Classic RK4 with ``substeps`` equal substeps over ``h`` [s]."""
    return _vector(unicycle.rk4_step(CASADI, _parts(x, 3), _parts(u, 2), h, substeps))


def step_function(kind: Discretisation, h: float, substeps: int = 4) -> ca.Function:
    """A CasADi Function F(x, u) -> x+ for one sample of ``h`` [s]."""
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    nxt = exact_step(x, u, h) if kind == "exact" else rk4_step(x, u, h, substeps)
    return ca.Function("F", [x, u], [nxt], ["x", "u"], ["x_next"])


def model_function(
    model: PredictionModel, kind: Discretisation, h: float, substeps: int = 4, adaptive: bool = False
) -> ca.Function:
    """One sample of ``h`` [s] of a prediction model: F(x, u) -> x+, or F(x, u, M) -> x+ where ``adaptive``.

    kinematic: x = (x, y, theta), u = the velocities held; the same Function as :func:`step_function`
    unless ``adaptive``. dynamic: x = (x, y, theta, u, w), u = the accelerations held, x+ = the pose of the
    velocity ramp and the velocities at its end. M (row-major, 4 entries) maps the commanded velocities to
    the robot's; in the dynamic model the velocity states are the commanded ones and the pose moves with
    M times them.
    """
    if model == "kinematic" and not adaptive:
        return step_function(kind, h, substeps)
    nx = 5 if model == "dynamic" else 3
    x, u, m = ca.SX.sym("x", nx), ca.SX.sym("u", 2), ca.SX.sym("M", 4)
    # Without adaptation, a sparse identity: M @ u is u itself, with no multiplications.
    mat = ca.vertcat(ca.horzcat(m[0], m[1]), ca.horzcat(m[2], m[3])) if adaptive else ca.SX.eye(2)
    if model == "kinematic":
        nxt = exact_step(x, mat @ u, h) if kind == "exact" else rk4_step(x, mat @ u, h, substeps)
    else:
        pose, velocity, accel = _parts(x, 3), _parts(mat @ x[3:], 2), _parts(mat @ u, 2)
        if kind == "exact":
            end = unicycle.ramp_exact(CASADI, pose, velocity, accel, h)
        else:
            end = unicycle.ramp_rk4(CASADI, pose, velocity, accel, h, substeps)
        nxt = ca.vertcat(*end, x[3:] + h * u)
    if not adaptive:
        return ca.Function("F", [x, u], [nxt], ["x", "u"], ["x_next"])
    return ca.Function("F", [x, u, m], [nxt], ["x", "u", "M"], ["x_next"])
