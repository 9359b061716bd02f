"""Successively linearised MPC (Garcia 1984): one QP per sample, nonlinear free response.

At each sample the unicycle is linearised around the measured state and the last input. The
nonlinear model (exact step) predicts the free response with the last input held; the linear model
predicts the effect of the input changes du(k+1) .. du(k+m). The QP has the same criterion and
constraints as the NLMPC; the lateral-acceleration bound |u w| <= a_lat, bilinear in the inputs, is
linearised at u(k) like the model. It is solved by ``controller.qp_solver`` (config_load makes qrqp
the default here).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from nlmpc_mj.config.schema import LinearisedConfig
from nlmpc_mj.controllers.base import SolveRecord
from nlmpc_mj.controllers.dynamics import exact_step
from nlmpc_mj.controllers.nlp import NU, NX, sqrt_psd
from nlmpc_mj.controllers.plan import PlanBuffer
from nlmpc_mj.controllers.solvers import qp_status, succeeded
from nlmpc_mj.references import Reference

QP_MAX_ITER = 2000
"""qrqp's iteration limit: the exponential weights span gamma^(p-1) = 2^19, and qrqp needs more than its
default iterations."""
QP_OPTIONS: dict[str, dict] = {
    "daqp": {"error_on_fail": False},
    "qrqp": {
        "print_iter": False,
        "print_header": False,
        "print_info": False,
        "error_on_fail": False,
        "max_iter": QP_MAX_ITER,
    },
}


def linearisation(state: np.ndarray | ca.SX, command: np.ndarray | ca.SX, dt: float):
    """Exact discretisation (Ad, Bd) of the unicycle linearised at (state, command).

    The continuous Jacobian Ac is nilpotent (Ac^2 = 0), so Ad = I + Ac dt and
    Bd = (I dt + Ac dt^2 / 2) Bc.
    """
    lib = ca if isinstance(state, ca.SX) else np
    c, s, u = lib.cos(state[2]), lib.sin(state[2]), command[0]
    zero = 0 * c
    Ac = _matrix(lib, [[zero, zero, -u * s], [zero, zero, u * c], [zero, zero, zero]])
    Bc = _matrix(lib, [[c, zero], [s, zero], [zero, zero + 1]])
    eye = np.eye(3)
    return eye + Ac * dt, (eye * dt + Ac * dt**2 / 2) @ Bc


def _matrix(lib, rows):
    if lib is np:
        return np.array(rows, dtype=float)
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def controllable(Ad: np.ndarray, Bd: np.ndarray, rtol: float = 1e-8) -> bool:
    """Whether (Ad, Bd) is controllable: rank [B, AB, A^2 B] = 3 (singular values, relative)."""
    blocks = [Bd, Ad @ Bd, Ad @ Ad @ Bd]
    sv = np.linalg.svd(np.hstack(blocks), compute_uv=False)
    return bool(sv[-1] > rtol * max(sv[0], 1e-300))


class LinearisedMpc:
    """MPC with a successively linearised model for optimisation and the nonlinear model for prediction.

    Args:
        cfg: The controller config (resolved).
        reference: The reference r(t).
        initial_input: u(k) before the first sample.
    """

    def __init__(self, cfg: LinearisedConfig, reference: Reference, initial_input: np.ndarray) -> None:
        if cfg.model != "kinematic":  # the loader rejects it; a guard for API users
            raise ValueError(f"the linearised MPC has the kinematic model only, not controller.model = {cfg.model!r}")
        self.cfg = cfg
        self.dt = float(cfg.dt)
        self.reference = reference
        self.u_prev = np.asarray(initial_input, dtype=float).copy()
        self.plan = PlanBuffer(cfg.m, self.u_prev)
        self._steps = np.arange(1, cfg.prediction_horizon + 1) * self.dt
        self._build()

    def _build(self) -> None:
        cfg, p, m = self.cfg, self.cfg.prediction_horizon, self.cfg.m
        x0, u_prev = ca.SX.sym("x0", NX), ca.SX.sym("u_prev", NU)
        refs = ca.SX.sym("r", NX, p)
        du = ca.SX.sym("du", NU, m)
        params = ca.vertcat(x0, u_prev, ca.vec(refs))
        Ad, Bd = linearisation(x0, u_prev, self.dt)
        Lq, Lp, Lr, Lo = (ca.DM(sqrt_psd(M)) for M in (cfg.Q, cfg.P, cfg.R, cfg.terminal_weight))
        free, dx, shift = x0, ca.SX.zeros(NX), ca.SX.zeros(NU)
        residuals, g, lbg, ubg, states, inputs = [], [], [], [], [x0], []
        lo = list(cfg.input_lower)
        hi = list(cfg.input_upper)
        for l in range(1, p + 1):
            if l <= m:
                shift = shift + du[:, l - 1]
                g.append(u_prev + shift)
                lbg += lo
                ubg += hi
            free = exact_step(free, u_prev, self.dt)
            dx = Ad @ dx + Bd @ shift
            x = free + dx
            states.append(x)
            inputs.append(u_prev + shift)
            residuals.append(np.sqrt(cfg.weight_growth ** (l - 1)) * (Lq @ (x - refs[:, l - 1])))
            if l <= m and cfg.lateral_accel_max is not None:
                # u w at u(k) + shift, to first order in the shift (a QP takes linear constraints only).
                g.append(u_prev[0] * u_prev[1] + u_prev[1] * shift[0] + u_prev[0] * shift[1])
                lbg.append(-cfg.lateral_accel_max)
                ubg.append(cfg.lateral_accel_max)
            if cfg.position_box is not None:
                g.append(x[:2])
                lbg += [cfg.position_box[0], cfg.position_box[2]]
                ubg += [cfg.position_box[1], cfg.position_box[3]]
        e_term = states[-1] - refs[:, p - 1]
        residuals.append(Lo @ e_term)
        for l in range(m):
            residuals += [Lp @ inputs[l], Lr @ du[:, l]]
        if cfg.terminal_constraint:
            g.append(e_term)
            lbg += [0.0] * NX
            ubg += [0.0] * NX
        qp = {"x": ca.vec(du), "p": params, "f": ca.sumsqr(ca.vertcat(*residuals)), "g": ca.vertcat(*g)}
        self.solver = ca.qpsol("linearised", cfg.qp_solver, qp, dict(QP_OPTIONS[cfg.qp_solver]))
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        rate = np.inf * np.ones(NU) if cfg.du_max is None else np.array(cfg.du_max)
        self.lbx, self.ubx = np.tile(-rate, m), np.tile(rate, m)
        self.predict = ca.Function("predict", [ca.vec(du), params], [ca.horzcat(*states), ca.horzcat(*inputs)])

    def compute(self, t: float, state: np.ndarray) -> tuple[np.ndarray, SolveRecord]:
        """Linearise, solve the QP, and return the input to hold and the solve record."""
        params = np.concatenate([state, self.u_prev, self.reference.state(t + self._steps).ravel()])
        start = time.perf_counter()
        Ad, Bd = linearisation(state, self.u_prev, self.dt)
        if not controllable(Ad, Bd):
            stats, z, cost, ok = (
                {"return_status": "uncontrollable_linearisation"},
                np.zeros(2 * self.cfg.m),
                np.nan,
                False,
            )
        else:
            guess = np.diff(np.vstack([self.u_prev, self.plan.shifted()]), axis=0).ravel()
            sol = self.solver(x0=guess, p=params, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
            stats = dict(self.solver.stats())
            z, cost = np.asarray(sol["x"]).ravel(), float(sol["f"])
            ok = succeeded(stats) and bool(np.all(np.isfinite(z)))
        elapsed = time.perf_counter() - start
        X, U = (np.asarray(v) for v in self.predict(z, params))
        u = self.plan.accept(U[:, : self.cfg.m].T) if ok else self.plan.fallback()
        self.u_prev = u
        record = SolveRecord(
            success=ok,
            status=qp_status(stats),
            iterations=int(stats.get("iter_count", stats.get("n_iter", 0)) or 0),
            solve_time=elapsed,
            cost=cost,
            predicted_states=X.T.copy(),
            predicted_inputs=U.T.copy(),
            fallback=not ok,
        )
        return u, record
