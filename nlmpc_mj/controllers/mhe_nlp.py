"""The moving-horizon estimator's least squares as a CasADi NLP, solved in one call (docs/estimation.md).

The window holds ``nodes`` samples; between consecutive ones an interval of ``arcs`` odometry arcs (runs of
summed wheel increments, zero-padded: a zero arc does not move the robot). Decision variables: each
sample's pose, then each sample's estimated parameters (one set for the window when they do not walk). The
residuals, each in units of its std, are

- the arrival cost L (x(0), p(0) - prior), L'L the prior's inverse covariance;
- each sample's measured pose, mask(i) (z(i) - x(i)) / measurement_std (mask 0: no measurement);
- each interval's process residual L(i) (x(i+1) - odometry(x(i), arcs(i), scales(p(i)))), L(i)'L(i) the
  inverse of the interval's pose-noise covariance;
- each interval's parameter walk (p(i+1) - p(i)) / walk(i).

Each residual involves one or two neighbouring samples, so the Jacobian is block-banded and its
Gauss-Newton Hessian cheap to form and to factorise (single shooting, with the noise as the variables, made
it dense: slower per sample and slower to compile, docs/estimation.md).

Only :mod:`nlmpc_mj.controllers` imports CasADi (docs/layout.md): the estimator (:mod:`nlmpc_mj.estimation.mhe`)
keeps the window and the arrival cost in NumPy and calls the Function built here.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from nlmpc_mj.config.schema import QpSolverName
from nlmpc_mj.controllers.dynamics import casadi_sinc
from nlmpc_mj.controllers.solvers import nlp_solver
from nlmpc_mj.drive import ARC_SERIES_BELOW, arc_sinc_series, dead_reckon
from nlmpc_mj.unicycle import Ops

ARC = Ops(ca.sin, ca.cos, casadi_sinc(arc_sinc_series, ARC_SERIES_BELOW))
"""The odometry's arcs in CasADi: the series of sin(a)/a below the same half-turn as in floats."""


@dataclass(frozen=True)
class MheLayout:
    """The shape of a window and where everything sits in the parameter and decision vectors.

    Parameters, in this order: radius [m], track [m], 1 / measurement_std (3), the prior (n), its
    square-root information L (n x n, column-major), per sample the measured pose (3) and its mask (1), per
    interval the arcs' wheel sums (arcs x 2, row-major) [rad], L(i) (3 x 3, column-major) and 1 / walk(i).
    n = 3 + the estimated parameters. Decision variables: the poses (3 per sample), then the parameters.

    Attributes:
        nodes: Samples in the window (``horizon``).
        arcs: Arcs per interval.
        estimated: Indices into (sL, sR, sB) of the estimated parameters.
        walk: Whether the parameters walk (one set per sample); else one set for the window.
    """

    nodes: int
    arcs: int
    estimated: tuple[int, ...]
    walk: bool = True

    @property
    def n_state(self) -> int:
        """Pose and estimated parameters."""
        return 3 + len(self.estimated)

    @property
    def n_par_sets(self) -> int:
        """Sets of parameters among the decision variables."""
        return self.nodes if self.walk else 1

    @property
    def n_w(self) -> int:
        """Decision variables."""
        return 3 * self.nodes + len(self.estimated) * self.n_par_sets

    @property
    def n_params(self) -> int:
        n, k = self.n_state, self.nodes
        return 5 + n + n * n + 4 * k + (k - 1) * (2 * self.arcs + 10)

    def pack(
        self,
        radius: float,
        track: float,
        info: np.ndarray,
        prior: np.ndarray,
        prior_info: np.ndarray,
        measured: np.ndarray,
        mask: np.ndarray,
        sums: np.ndarray,
        process_info: np.ndarray,
        walk_info: np.ndarray,
    ) -> np.ndarray:
        """The parameter vector: ``measured`` (nodes, 3), ``mask`` (nodes,), ``sums`` (nodes - 1, arcs, 2),
        ``process_info`` (nodes - 1, 3, 3) (the L(i)), ``walk_info`` (nodes - 1,) (the 1 / walk(i))."""
        k = len(sums)
        intervals = np.concatenate(
            [sums.reshape(k, 2 * self.arcs), process_info.transpose(0, 2, 1).reshape(k, 9), walk_info[:, None]],
            axis=1,
        )
        return np.concatenate(
            [
                [radius, track],
                info,
                prior,
                prior_info.ravel(order="F"),
                np.column_stack([measured, mask]).ravel(),
                intervals.ravel(),
            ]
        )

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(poses (nodes, 3), parameters (nodes, n_par)) from a decision vector (shared ones repeated)."""
        k, n_par = self.nodes, len(self.estimated)
        poses = w[: 3 * k].reshape(k, 3)
        params = w[3 * k :].reshape(self.n_par_sets, n_par)
        return poses, params if self.walk else np.repeat(params, k, axis=0)

    def join(self, poses: np.ndarray, params: np.ndarray) -> np.ndarray:
        """The decision vector of poses (nodes, 3) and parameters (nodes, n_par) (the first set if shared)."""
        return np.concatenate([poses.ravel(), (params if self.walk else params[:1]).ravel()])


def odometry(pose, sums, scales, radius, track):
    """:func:`nlmpc_mj.estimation.odometry.integrate`'s end pose in CasADi: :func:`nlmpc_mj.drive.dead_reckon`,
    the same arcs, the same series.

    Args:
        pose: Start pose (3).
        sums: Wheel sums (m, 2) [rad], one arc per row.
        scales: (sL, sR, sB).
        radius: Wheel radius [m].
        track: Track width [m].
    """
    rows = [(sums[j, 0], sums[j, 1]) for j in range(sums.shape[0])]
    return ca.vertcat(*dead_reckon(ARC, (pose[0], pose[1], pose[2]), rows, scales, radius, track))


@dataclass(frozen=True)
class MheProblem:
    """A built MHE problem.

    Attributes:
        layout: Its shape.
        nlp: ``{"x", "p", "f", "g"}`` (SX; no constraints).
        residual: Function (w, p) -> r with f = r'r.
    """

    layout: MheLayout
    nlp: dict
    residual: ca.Function


def build_mhe(layout: MheLayout) -> MheProblem:
    """The window's least squares (the module docstring) as an NLP."""
    lo = layout
    n, k, m, n_par = lo.n_state, lo.nodes, lo.arcs, len(lo.estimated)
    par = ca.SX.sym("p", lo.n_params)
    w = ca.SX.sym("w", lo.n_w)
    radius, track, info = par[0], par[1], par[2:5]
    at = 5
    prior = par[at : at + n]
    at += n
    prior_info = ca.reshape(par[at : at + n * n], n, n)
    at += n * n
    nodes = ca.reshape(par[at : at + 4 * k], 4, k)
    at += 4 * k
    per = 2 * m + 10
    intervals = ca.reshape(par[at : at + per * (k - 1)], per, k - 1)
    X = ca.reshape(w[: 3 * k], 3, k)
    P = ca.reshape(w[3 * k :], n_par, lo.n_par_sets)

    def params(i: int):
        return P[:, i if lo.walk else 0]

    residuals = [prior_info @ (ca.vertcat(X[:, 0], params(0)) - prior)]
    for i in range(k):
        residuals.append(nodes[3, i] * info * (nodes[:3, i] - X[:, i]))
    for i in range(k - 1):
        column = intervals[:, i]
        sums = ca.reshape(column[: 2 * m], 2, m).T
        process_info = ca.reshape(column[2 * m : 2 * m + 9], 3, 3)
        scales = [ca.SX(1.0)] * 3
        for j, index in enumerate(lo.estimated):
            scales[index] = params(i)[j]
        moved = odometry(X[:, i], sums, scales, radius, track)
        residuals.append(process_info @ (X[:, i + 1] - moved))
        if lo.walk and n_par:
            residuals.append(column[2 * m + 9] * (params(i + 1) - params(i)))
    residual = ca.vertcat(*residuals)
    nlp = {"x": w, "p": par, "f": ca.sumsqr(residual), "g": ca.SX(0, 1)}
    return MheProblem(layout=lo, nlp=nlp, residual=ca.Function("mhe_residual", [w, par], [residual], ["w", "p"], ["r"]))


def gauss_newton(problem: MheProblem) -> ca.Function:
    """hess_lag(x, p, lam_f, lam_g) = lam_f * 2 J_r' J_r: the least squares' Gauss-Newton Hessian (PSD)."""
    w, par = problem.nlp["x"], problem.nlp["p"]
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", 0)
    jac = ca.jacobian(problem.residual(w, par), w)
    hess = lam_f * 2 * (jac.T @ jac)
    return ca.Function("mhe_hess_lag", [w, par, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess"])


MAX_ITER = 20
"""sqpmethod's iteration limit; warm-started, a solve takes two to four iterations (docs/estimation.md)."""
STATIONARITY_TOL = 1e-3
"""sqpmethod's tol_du on the cost's gradient. The residuals are in units of their std, so the Hessian is at
least 2 / measurement_std^2 (8e4 /m^2 by default) on a pose and 2 / initial_parameter_std^2 (800) on a
parameter: a gradient of 1e-3 leaves steps of about 1e-8 m and 1e-6. Gauss-Newton converges linearly here
(the residuals are the noise, not small), so a stricter tolerance buys iterations for digits far below the
noise (docs/estimation.md)."""


QP_SOLVER: QpSolverName = "qrqp"
"""The QP solver: qrqp factorises the banded Hessian sparsely, daqp densely. Interleaved on the benchmark's
stream with the three scales, identical estimates (to 1e-15), medians per sample of 0.46 ms (qrqp) and
0.54 ms (daqp) at horizon 10, 0.58 and 1.28 ms at horizon 20 (docs/estimation.md)."""


@functools.lru_cache(maxsize=16)
def sample_function(layout: MheLayout, jit: bool = True, qp_solver: QpSolverName = QP_SOLVER) -> ca.Function:
    """One Function per sample: ``[parameters, warm start w]`` -> ``[w, cost]``, the solve inside
    (sqpmethod, Gauss-Newton Hessian, ``qp_solver``; f, its gradient and the Hessian compiled to C where
    ``jit`` and a compiler allow). Its ``stats()`` are the solve's. Kept per process: it holds no state
    between calls."""
    problem = build_mhe(layout)
    solver = nlp_solver(problem.nlp, "sqp", MAX_ITER, gauss_newton(problem), jit, qp_solver, STATIONARITY_TOL)
    z = ca.MX.sym("z", layout.n_params + layout.n_w)
    sol = solver(x0=z[layout.n_params :], p=z[: layout.n_params])
    return ca.Function("mhe_sample", [z], [ca.vertcat(sol["x"], sol["f"])], ["z"], ["out"])
