"""The kinematic-model NLMPC: solve problem (6) every sample, warm-started, never raising."""

from __future__ import annotations

import time

import numpy as np

from nlmpc_mj.config import ControllerConfig
from nlmpc_mj.controllers.base import SolveRecord
from nlmpc_mj.controllers.nlp import build_nlp, gauss_newton_hessian, parameter_vector
from nlmpc_mj.controllers.plan import PlanBuffer
from nlmpc_mj.controllers.solvers import nlp_solver, succeeded, violation
from nlmpc_mj.references import Reference


class Nlmpc:
    """Nonlinear MPC on the exact (or RK4) unicycle, with the paper's criterion (5).

    Args:
        cfg: The controller config (resolved: dt and control_horizon set).
        reference: The reference r(t).
        initial_input: u(k) before the first sample, [m/s, rad/s].
    """

    def __init__(self, cfg: ControllerConfig, reference: Reference, initial_input: np.ndarray) -> None:
        self.cfg = cfg
        self.dt = float(cfg.dt)
        self.reference = reference
        self.problem = build_nlp(cfg)
        pb = self.problem
        hess = gauss_newton_hessian(pb) if cfg.solver in ("sqp", "rti") else None
        self.solver = nlp_solver(pb.nlp, cfg.solver, cfg.max_iter, hess, cfg.jit)
        self.u_prev = np.asarray(initial_input, dtype=float).copy()
        self.plan = PlanBuffer(cfg.m, self.u_prev)
        self._steps = np.arange(1, cfg.prediction_horizon + 1) * self.dt

    def compute(self, t: float, state: np.ndarray) -> tuple[np.ndarray, SolveRecord]:
        """Solve at time ``t`` [s] from the measured ``state``; return the input to hold and the record."""
        pb = self.problem
        params = parameter_vector(state, self.u_prev, self.reference.state(t + self._steps))
        guess = pb.guess(state, self.plan.shifted().T)
        start = time.perf_counter()
        try:
            sol = self.solver(x0=guess, p=params, lbx=pb.lbx, ubx=pb.ubx, lbg=pb.lbg, ubg=pb.ubg)
            stats = _stats(self.solver)
            gap = violation(sol["x"], sol["g"], pb.lbx, pb.ubx, pb.lbg, pb.ubg)
            ok = succeeded(stats, gap, rti=self.cfg.solver == "rti") and bool(np.all(np.isfinite(np.asarray(sol["x"]))))
            w, cost = sol["x"], float(sol["f"])
        except RuntimeError as exc:  # an evaluation error inside CasADi: a failed solve, not a crash
            stats, ok, w, cost = {"return_status": f"error: {exc}".splitlines()[0]}, False, guess, np.nan
        elapsed = time.perf_counter() - start
        X, U = (np.asarray(v) for v in pb.unpack(w, params))
        u = self.plan.accept(U[:, : pb.control_horizon].T) if ok else self.plan.fallback()
        self.u_prev = u
        record = SolveRecord(
            success=bool(ok),
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", 0)),
            solve_time=elapsed,
            cost=cost,
            predicted_states=X.T.copy(),
            predicted_inputs=U.T.copy(),
            fallback=not ok,
        )
        return u, record


def _stats(solver) -> dict:
    # CasADi's sqpmethod can fail inside stats() after a failed QP ("construction from null").
    try:
        return dict(solver.stats())
    except RuntimeError:
        return {"return_status": "stats_unavailable", "success": False}
