"""Creating CasADi solvers with quiet, failure-tolerant options."""

from __future__ import annotations

import casadi as ca
import numpy as np

from nlmpc_mj.config import SolverName

# Statuses that count as a usable solution besides stats()["success"].
ACCEPTABLE = {"Solve_Succeeded", "Solved_To_Acceptable_Level", "SOLVER_RET_SUCCESS"}


def nlp_solver(nlp: dict, solver: SolverName, max_iter: int, hess_lag: ca.Function | None = None) -> ca.Function:
    """An ``nlpsol`` for the NLMPC problem that never raises on a failed solve.

    Args:
        nlp: The NLP expressions.
        solver: "ipopt" (exact Hessian) or "sqp" (sqpmethod with qrqp).
        max_iter: Iteration limit.
        hess_lag: For "sqp", the (Gauss-Newton) Hessian of the Lagrangian to use.
    """
    if solver == "ipopt":
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter,
            "print_time": False,
            "error_on_fail": False,
        }
        return ca.nlpsol("nlmpc", "ipopt", nlp, opts)
    opts = {
        "qpsol": "qrqp",
        "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
        "max_iter": max_iter,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        "error_on_fail": False,
    }
    if hess_lag is not None:
        # The exact Hessian of the unicycle NLP is indefinite; with convexification sqpmethod failed
        # on terminal constraints and multiple shooting. A Gauss-Newton Hessian is PSD and exact up
        # to constraint curvature for this least-squares cost.
        opts["hess_lag"] = hess_lag
    return ca.nlpsol("nlmpc", "sqpmethod", nlp, opts)


# sqpmethod stops with this status when a warm start is already optimal and the step is below
# min_step_size, before it re-checks the multipliers; the point is then usable if it is feasible.
STALLED = "Search_Direction_Becomes_Too_Small"
FEASIBILITY_TOL = 1e-6


def succeeded(stats: dict, violation: float = 0.0) -> bool:
    """Whether a solve's stats describe a usable solution.

    Args:
        stats: The solver's ``stats()``.
        violation: Largest constraint violation of the returned point (bounds and g).
    """
    status = stats.get("return_status")
    if status == STALLED:
        return violation <= FEASIBILITY_TOL
    return bool(stats.get("success")) or status in ACCEPTABLE


def violation(x, g, lbx, ubx, lbg, ubg) -> float:
    """The largest violation of lbx <= x <= ubx and lbg <= g <= ubg."""
    x, g = np.asarray(x).ravel(), np.asarray(g).ravel()
    parts = [np.zeros(1), lbx - x, x - ubx]
    if g.size:
        parts += [lbg - g, g - ubg]
    return float(np.max(np.concatenate(parts)))
