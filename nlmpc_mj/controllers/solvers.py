"""Creating CasADi solvers with quiet, failure-tolerant options."""

from __future__ import annotations

import os
import shutil
import sys

import casadi as ca
import numpy as np

from nlmpc_mj.config import SolverName

# Statuses that count as a usable solution besides stats()["success"].
ACCEPTABLE = {"Solve_Succeeded", "Solved_To_Acceptable_Level", "SOLVER_RET_SUCCESS"}
RTI_DONE = "Maximum_Iterations_Exceeded"
"""An RTI solve stops after its one iteration by design."""


def nlp_solver(
    nlp: dict,
    solver: SolverName,
    max_iter: int,
    hess_lag: ca.Function | None = None,
    jit: bool = False,
) -> ca.Function:
    """An ``nlpsol`` for the NLMPC problem that never raises on a failed solve.

    Args:
        nlp: The NLP expressions.
        solver: "sqp", "rti" (one SQP iteration) or "ipopt".
        max_iter: Iteration limit (ignored by "rti").
        hess_lag: For "sqp" and "rti", the (Gauss-Newton) Hessian of the Lagrangian.
        jit: Compile the functions with the system's C compiler; if that fails, build without.
    """
    opts = _options(solver, max_iter, hess_lag)
    plugin = {"sqp": "sqpmethod", "rti": "sqpmethod"}.get(solver, solver)
    if jit:
        compiled = _try_jit(nlp, plugin, opts)
        if compiled is not None:
            return compiled
    return ca.nlpsol("nlmpc", plugin, nlp, opts)


def _options(solver: SolverName, max_iter: int, hess_lag) -> dict:
    if solver == "ipopt":
        return {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter,
            "print_time": False,
            "error_on_fail": False,
        }
    opts = {
        "qpsol": "qrqp",
        "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
        "max_iter": 1 if solver == "rti" else max_iter,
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
    return opts


JIT_OPTIONS = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}}
jit_fallbacks: list[str] = []
"""Why jit was skipped, one entry per fallback (for tests and reports)."""


def _try_jit(nlp: dict, plugin: str, opts: dict) -> ca.Function | None:
    if shutil.which(os.environ.get("CC", "gcc")) is None and shutil.which("cc") is None:
        jit_fallbacks.append("no C compiler on PATH")
        return None
    try:
        return ca.nlpsol("nlmpc", plugin, nlp, {**opts, **JIT_OPTIONS})
    except RuntimeError as exc:  # compiler present but unusable: run uncompiled, say why once
        reason = str(exc).strip().splitlines()[-1][:200]
        jit_fallbacks.append(reason)
        print(f"warning: jit compilation failed, running uncompiled: {reason}", file=sys.stderr)
        return None


# sqpmethod stops with this status when a warm start is already optimal and the step is below
# min_step_size, before it re-checks the multipliers; the point is then usable if it is feasible.
STALLED = "Search_Direction_Becomes_Too_Small"
FEASIBILITY_TOL = 1e-6


def succeeded(stats: dict, violation: float = 0.0, rti: bool = False) -> bool:
    """Whether a solve's stats describe a usable solution.

    Args:
        stats: The solver's ``stats()``.
        violation: Largest constraint violation of the returned point (bounds and g).
        rti: A real-time iteration: one QP step is the whole solve, so the iteration limit is success.
    """
    status = stats.get("return_status")
    if rti:
        return status in ACCEPTABLE or status in (RTI_DONE, STALLED) or bool(stats.get("success"))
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
