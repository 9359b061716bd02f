"""The unicycle as CasADi SX expressions: exact and RK4 discretisations for held inputs."""

from __future__ import annotations

import casadi as ca

from nlmpc_mj.config.schema import Discretisation


def continuous(x: ca.SX, u: ca.SX) -> ca.SX:
    """x' = [u cos th, u sin th, w]."""
    return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])


def exact_step(x: ca.SX, u: ca.SX, h: float) -> ca.SX:
    """The exact solution after ``h`` [s] with the input held; regular at w = 0."""
    half = 0.5 * u[1] * h
    small = ca.fabs(half) < 1e-4
    # Guard the division so that neither branch of if_else produces NaN (CasADi evaluates both).
    safe = ca.if_else(small, 1.0, half)
    sinc = ca.if_else(small, 1.0 - half**2 / 6.0, ca.sin(safe) / safe)
    d = u[0] * h * sinc
    return ca.vertcat(x[0] + d * ca.cos(x[2] + half), x[1] + d * ca.sin(x[2] + half), x[2] + 2.0 * half)


def rk4_step(x: ca.SX, u: ca.SX, h: float, substeps: int) -> ca.SX:
    """Classic RK4 with ``substeps`` equal substeps over ``h`` [s]."""
    dt = h / substeps
    for _ in range(substeps):
        k1 = continuous(x, u)
        k2 = continuous(x + 0.5 * dt * k1, u)
        k3 = continuous(x + 0.5 * dt * k2, u)
        k4 = continuous(x + dt * k3, u)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def step_function(kind: Discretisation, h: float, substeps: int = 4) -> ca.Function:
    """A CasADi Function F(x, u) -> x+ for one sample of ``h`` [s]."""
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    nxt = exact_step(x, u, h) if kind == "exact" else rk4_step(x, u, h, substeps)
    return ca.Function("F", [x, u], [nxt], ["x", "u"], ["x_next"])
