"""The NLMPC problem (6) for criterion (5), built as a CasADi NLP: building apart from solving.

Decision variables: single shooting holds u(k+1) .. u(k+m); multiple shooting holds them
interleaved stage by stage with the predicted states x(k+1) .. x(k+p). Parameters: the measured
state x(k), the previous input u(k), and the reference poses r(k+1) .. r(k+p).

Constraints g, in this order: multiple shooting's dynamics (or single shooting's position box) per
stage; per input l = 1..m the rate bound du(k+l) and the lateral-acceleration bound |u w| <= a_lat;
the terminal constraint.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from nlmpc_mj.config.schema import ControllerConfig
from nlmpc_mj.controllers.dynamics import step_function

NX, NU = 3, 2


@dataclass(frozen=True)
class NlpProblem:
    """A built NLMPC problem, ready for ``nlpsol``.

    Attributes:
        nlp: ``{"x", "p", "f", "g"}`` as SX expressions.
        lbx, ubx: Bounds on the decision vector.
        lbg, ubg: Bounds on the constraint vector.
        unpack: Function (w, p) -> (X, U): predicted states (3, p+1) and inputs (2, p).
        guess: Function (x0, U) -> w: a decision vector from an input plan U (2, m), with the states
            (multiple shooting) rolled out from x0.
        cost: Function (w, p) -> J, the objective.
        residual: Function (w, p) -> r with J = r'r (for a Gauss-Newton Hessian).
        horizon: p.
        control_horizon: m.
    """

    nlp: dict[str, ca.SX]
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    unpack: ca.Function
    guess: ca.Function
    cost: ca.Function
    residual: ca.Function
    horizon: int
    control_horizon: int


def parameter_vector(state: np.ndarray, previous_input: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """Pack x(k), u(k) and r(k+1..k+p) (shape (p, 3)) into the NLP's parameter vector."""
    return np.concatenate([state, previous_input, np.asarray(refs).ravel()])


def build_nlp(cfg: ControllerConfig) -> NlpProblem:
    """Build the NLP of a controller config (problem (6) with criterion (5))."""
    p, m = cfg.prediction_horizon, cfg.m
    step = step_function(cfg.discretisation, cfg.dt, cfg.rk4_substeps)
    x0 = ca.SX.sym("x0", NX)
    u_prev = ca.SX.sym("u_prev", NU)
    refs = ca.SX.sym("r", NX, p)  # column l-1 holds r(k+l)
    params = ca.vertcat(x0, u_prev, ca.vec(refs))
    U = ca.SX.sym("U", NU, m)
    multiple = cfg.transcription == "multiple_shooting"
    Xs = ca.SX.sym("X", NX, p) if multiple else None

    # The cost is a sum of squares r'r: each weight W enters as its symmetric square root.
    Lq, Lp, Lr, Lo = (ca.DM(sqrt_psd(M)) for M in (cfg.Q, cfg.P, cfg.R, cfg.terminal_weight))
    u_lo = np.array(cfg.input_lower)
    u_hi = np.array(cfg.input_upper)

    residuals: list[ca.SX] = []
    g, lbg, ubg = [], [], []
    states = [x0]
    x = x0
    for l in range(1, p + 1):
        u_l = U[:, min(l, m) - 1]
        x_next = step(x, u_l)
        if Xs is not None:  # multiple shooting
            g.append(Xs[:, l - 1] - x_next)
            lbg += [0.0] * NX
            ubg += [0.0] * NX
            x = Xs[:, l - 1]
        else:
            x = x_next
        states.append(x)
        e = x - refs[:, l - 1]
        residuals.append(np.sqrt(cfg.weight_growth ** (l - 1)) * (Lq @ e))
        if cfg.position_box is not None and not multiple:
            g.append(x[:2])
            lbg += [cfg.position_box[0], cfg.position_box[2]]
            ubg += [cfg.position_box[1], cfg.position_box[3]]
    e_term = states[-1] - refs[:, p - 1]
    residuals.append(Lo @ e_term)
    prev = u_prev
    for l in range(m):
        du = U[:, l] - prev
        residuals += [Lp @ U[:, l], Lr @ du]
        if cfg.du_max is not None:
            g.append(du)
            lbg += [-cfg.du_max[0], -cfg.du_max[1]]
            ubg += [cfg.du_max[0], cfg.du_max[1]]
        if cfg.lateral_accel_max is not None:
            # Nonlinear, so in g: sqpmethod linearises it each iteration (the Gauss-Newton Hessian leaves
            # out its curvature); inputs after k+m repeat u(k+m) and need no row of their own.
            g.append(U[0, l] * U[1, l])
            lbg.append(-cfg.lateral_accel_max)
            ubg.append(cfg.lateral_accel_max)
        prev = U[:, l]
    if cfg.terminal_constraint:
        g.append(e_term)
        lbg += [0.0] * NX
        ubg += [0.0] * NX

    residual = ca.vertcat(*residuals)
    cost = ca.sumsqr(residual)
    w, lbx, ubx = _decision_vector(U, Xs, p, m, u_lo, u_hi, cfg.position_box)
    X = ca.horzcat(*states)
    U_full = ca.horzcat(*[U[:, min(l, m) - 1] for l in range(1, p + 1)])
    nlp = {"x": w, "p": params, "f": cost, "g": ca.vertcat(*g) if g else ca.SX(0, 1)}
    unpack = ca.Function("unpack", [w, params], [X, U_full], ["w", "p"], ["X", "U"])
    guess = _guess_function(U, Xs, w, step, p, m)
    return NlpProblem(
        nlp=nlp,
        lbx=lbx,
        ubx=ubx,
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        unpack=unpack,
        guess=guess,
        cost=ca.Function("cost", [w, params], [cost], ["w", "p"], ["J"]),
        residual=ca.Function("residual", [w, params], [residual], ["w", "p"], ["r"]),
        horizon=p,
        control_horizon=m,
    )


def sqrt_psd(matrix: tuple[tuple[float, ...], ...]) -> np.ndarray:
    """The symmetric square root L of a PSD weight W (L @ L = W)."""
    values, vectors = np.linalg.eigh(np.array(matrix, dtype=float))
    return vectors @ np.diag(np.sqrt(np.clip(values, 0.0, None))) @ vectors.T


def gauss_newton_hessian(problem: NlpProblem) -> ca.Function:
    """hess_lag(x, p, lam_f, lam_g) = lam_f * 2 J_r' J_r, ignoring constraint curvature (PSD)."""
    w, params = problem.nlp["x"], problem.nlp["p"]
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", problem.nlp["g"].numel())
    jac = ca.jacobian(problem.residual(w, params), w)
    hess = lam_f * 2 * (jac.T @ jac)
    return ca.Function("hess_lag", [w, params, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess"])


def _decision_vector(U, Xs, p, m, u_lo, u_hi, box):
    """Stage-wise ordering u1 [x1] u2 [x2] ... with the matching simple bounds."""
    parts, lbx, ubx = [], [], []
    x_lo = np.array([-np.inf, -np.inf, -np.inf])
    x_hi = -x_lo
    if box is not None:
        x_lo = np.array([box[0], box[2], -np.inf])
        x_hi = np.array([box[1], box[3], np.inf])
    for l in range(1, p + 1):
        if l <= m:
            parts.append(U[:, l - 1])
            lbx.append(u_lo)
            ubx.append(u_hi)
        if Xs is not None:
            parts.append(Xs[:, l - 1])
            lbx.append(x_lo)
            ubx.append(x_hi)
    return ca.vertcat(*parts), np.concatenate(lbx), np.concatenate(ubx)


def _guess_function(U, Xs, w, step, p, m) -> ca.Function:
    x0 = ca.SX.sym("x0", NX)
    if Xs is None:
        return ca.Function("guess", [x0, U], [w], ["x0", "U"], ["w"])
    x = x0
    rolled = []
    for l in range(1, p + 1):
        x = step(x, U[:, min(l, m) - 1])
        rolled.append(x)
    values = ca.substitute([w], [ca.vec(Xs)], [ca.vec(ca.horzcat(*rolled))])[0]
    return ca.Function("guess", [x0, U], [values], ["x0", "U"], ["w"])
