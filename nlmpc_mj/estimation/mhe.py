"""The moving-horizon estimator: the last ``horizon`` samples fitted by least squares, warm-started.

The model and the noise are the EKF's (:mod:`.ekf`): odometry on summed wheel increments, encoder noise and
a pose random walk per interval between samples (their covariance, as the EKF's prediction grows it, at the
dead-reckoned estimate), a random walk of each estimated parameter, and the measured pose. The window's
least squares is built and solved in :mod:`nlmpc_mj.controllers.mhe_nlp`; this module keeps the window,
the arrival cost and the warm start. The arrival cost is the EKF's prior of the window's first sample:
when a sample leaves the window, its measurement corrects the prior and the interval after it predicts it
forward, linearised at the last solve's estimate of that sample (exact for a linear model, where the
estimate is then the full-information one). docs/estimation.md states the method.
"""

from __future__ import annotations

import math

import numpy as np

from nlmpc_mj.config.schema import ESTIMATED_PARAMETERS, MheConfig, QpSolverName
from nlmpc_mj.controllers.mhe_nlp import QP_SOLVER, MheLayout, sample_function
from nlmpc_mj.controllers.solvers import BufferedCall, succeeded
from nlmpc_mj.drive import NOMINAL_SCALES
from nlmpc_mj.estimation.ekf import GATE, wrap
from nlmpc_mj.estimation.odometry import integrate
from nlmpc_mj.estimation.state import PoseAndScales

ARCS = 3
"""Arcs per interval the window is first built for: the observer splits a sample where a command starts to
apply and again when the wheels have caught up, so at most three with a computation delay. An interval
with more rebuilds the window for them (fewer are zero-padded: a zero arc does not move the robot)."""


FLOOR = 1e-3
"""The smallest std of an interval's pose noise, relative to the smallest measurement std (and of the
parameters' walk, relative to initial_parameter_std): an interval without noise (no time passed, or exact
odometry) weighs a thousand times the measurement instead of infinitely (its residual a near-constraint)."""


class Mhe(PoseAndScales):
    """A moving-horizon estimator of pose and scales (the interface of :class:`~.ekf.Ekf`).

    Args:
        cfg: The estimator's settings (``horizon`` samples in the window).
        radius: Nominal wheel radius [m].
        track: Nominal track width [m].
        timestep: The plant step the increments come at [s].
        pose: The first estimate's pose [m, m, rad] (the first measurement), the prior of the first sample.
        qp_solver: The SQP's QP solver (:data:`~nlmpc_mj.controllers.mhe_nlp.QP_SOLVER` by default).
        jit: Run the solver's functions compiled to C (where a compiler allows).

    Attributes:
        estimated: Indices into (sL, sR, sB) of the estimated parameters.
        failures: Solves that failed (the estimate then is the dead-reckoned previous one).
        solves: Solves attempted.
        status: The last solve's status.
        iterations: The last solve's SQP iterations.
    """

    def __init__(
        self,
        cfg: MheConfig,
        radius: float,
        track: float,
        timestep: float,
        pose: np.ndarray,
        *,
        qp_solver: QpSolverName = QP_SOLVER,
        jit: bool = True,
        gate: float = GATE,
    ) -> None:
        self.radius, self.track, self.timestep = radius, track, timestep
        self.gate = gate
        self.qp_solver, self.jit = qp_solver, jit
        self.horizon = cfg.horizon
        self.estimated = [ESTIMATED_PARAMETERS.index(name) for name in cfg.estimate]
        n = self.n = 3 + len(self.estimated)
        self.info = 1.0 / np.asarray(cfg.measurement_std, dtype=float)
        self.R = np.diag(np.square(cfg.measurement_std))
        self.pose_walk = np.square(np.asarray(cfg.process_std, dtype=float))
        self.parameter_walk = cfg.parameter_std**2
        self.increment_var = (cfg.encoder_std * timestep) ** 2
        self.walks = bool(self.estimated) and cfg.parameter_std > 0
        self.pose_floor = (FLOOR * float(min(cfg.measurement_std))) ** 2
        self.walk_floor = FLOOR * cfg.initial_parameter_std
        self.x = np.concatenate([np.asarray(pose, dtype=float), np.ones(n - 3)])
        # The arrival cost: the prior of the window's first sample, before its own measurement.
        self.prior = self.x.copy()
        self.prior_cov = np.diag(np.concatenate([np.square(cfg.initial_std), [cfg.initial_parameter_std**2] * (n - 3)]))
        # The window: per sample its measurement (the first has none: the prior is that measurement) and its
        # estimate (the last solve's, the warm start of the next); per interval between samples its arcs,
        # pose-noise covariance and parameter walk std.
        self.measured: list[np.ndarray] = [self.x[:3].copy()]
        self.mask: list[float] = [0.0]
        self.states: list[np.ndarray] = [self.x.copy()]
        self.sums: list[np.ndarray] = []
        self.process_cov: list[np.ndarray] = []  # Q(i)
        self.walk: list[float] = []
        self.process_info: list[np.ndarray] = []  # L(i), L(i)'L(i) = the interval's inverse pose covariance
        self._prior_info = _sqrt_information(self.prior_cov)
        self._pending: list[np.ndarray] = []  # arcs predicted since the last correction
        self._pending_cov = np.zeros((3, 3))
        self._pending_time = 0.0
        self.failures = 0
        self.solves = 0
        self.status = "not solved"
        self.iterations = 0
        self._arcs = 0
        self._call: BufferedCall | None = None
        self._layout: MheLayout | None = None

    def predict(self, sums: np.ndarray, steps: np.ndarray) -> None:
        """Dead-reckon runs of wheel increments, summed (m, 2) [rad] over ``steps`` (m,) plant steps each (each
        run one arc, :func:`.odometry.integrate`); they join the window's next interval."""
        if len(sums) == 0:
            return
        sums = np.asarray(sums, dtype=float).reshape(-1, 2)
        steps = np.asarray(steps, dtype=float)
        motion = integrate(self.x[:3], sums, self.scales, self.radius, self.track, derivatives=True)
        # The EKF's pose covariance growth over these arcs (ekf.py), carried over any earlier ones.
        F = np.eye(3)
        F[:, 2] = motion.d_theta0
        G = (motion.d_wheels * np.sqrt(steps * self.increment_var)[:, None, None]).transpose(1, 0, 2).reshape(3, -1)
        duration = float(steps.sum()) * self.timestep
        self._pending_cov = F @ self._pending_cov @ F.T + G @ G.T + np.diag(self.pose_walk * duration)
        self._pending_time += duration
        self._pending.append(sums)
        self.x[:3] = motion.pose

    def correct(self, measured: np.ndarray) -> None:
        """Fuse a measured pose [x, y, theta]: the sample joins the window (the oldest leaves it when it is
        full) and the window is solved. Never raises: a failed solve keeps the dead-reckoned estimate."""
        z = np.asarray(measured, dtype=float).copy()
        usable = bool(np.all(np.isfinite(z)))
        if not usable:  # no measurement at this sample: the node is odometry alone
            z = self.x[:3].copy()
        if np.isfinite(self.x[2]):  # (wrap raises on NaN, which non-finite increments leave)
            z[2] = self.x[2] + wrap(float(z[2] - self.x[2]))  # the heading nearest the prediction
        self.sums.append(np.concatenate(self._pending) if self._pending else np.zeros((0, 2)))
        cov = self._pending_cov
        if usable and self.states:
            # The EKF's slip gate: a measurement further from the dead-reckoned pose than the interval's noise
            # and the measurement's explain (wheel slip) inflates the interval's process noise until it is
            # plausible, so that the slip moves the poses and not the estimated parameters.
            innovation = z - self.x[:3]
            nis = float(innovation @ np.linalg.solve(cov + self.R, innovation))
            if nis > self.gate:
                cov = cov * (nis / self.gate)
        self.process_cov.append(cov)
        self.process_info.append(_sqrt_information(cov, self.pose_floor))
        self.walk.append(math.sqrt(self.parameter_walk * self._pending_time))
        self._pending, self._pending_cov, self._pending_time = [], np.zeros((3, 3)), 0.0
        if len(self.states) == self.horizon:
            self._shift()
        self.measured.append(z)
        self.mask.append(1.0 if usable else 0.0)
        self.states.append(self.x.copy())
        self._solve()

    def _shift(self) -> None:
        """Drop the window's first sample: its measurement and the interval after it go into the arrival cost,
        linearised at its last estimate."""
        n = self.n
        prior, cov = self.prior, self.prior_cov
        if self.mask[0]:
            innovation = self.measured[0] - prior[:3]
            K = np.linalg.solve(cov[:3, :3] + self.R, cov[:3, :]).T
            prior = prior + K @ innovation
            cov = cov - K @ cov[:3, :]
        at = self.states[0]
        scales = NOMINAL_SCALES.copy()
        scales[self.estimated] = at[3:]
        motion = integrate(at[:3], self.sums[0], scales, self.radius, self.track, derivatives=True)
        F = np.eye(n)
        F[:3, 2] = motion.d_theta0
        F[:3, 3:] = motion.d_scales[:, self.estimated]
        moved = prior.copy()
        moved[:3] = motion.pose + F[:3] @ (prior - at)
        cov = F @ cov @ F.T
        cov[:3, :3] += self.process_cov[0]
        if self.walks:
            cov[3:, 3:] += np.eye(n - 3) * self.walk[0] ** 2
        self.prior, self.prior_cov = moved, 0.5 * (cov + cov.T)
        self._prior_info = _sqrt_information(self.prior_cov)
        for window in (
            self.measured,
            self.mask,
            self.states,
            self.sums,
            self.process_cov,
            self.walk,
            self.process_info,
        ):
            del window[0]

    def _solve(self) -> None:
        """Solve the window from the last estimates (the new sample's dead-reckoned); on success take its
        last sample's estimate."""
        k, N = len(self.states), self.horizon
        self.solves += 1
        arcs = max([len(s) for s in self.sums] + [1])
        if self._call is None or arcs > self._arcs:
            self._arcs = max(arcs, ARCS)
            self._layout = MheLayout(N, self._arcs, tuple(self.estimated), self.walks)
            self._call = BufferedCall(sample_function(self._layout, self.jit, self.qp_solver))
        layout, call = self._layout, self._call
        assert layout is not None
        # Samples beyond the window's fill copy its last one: no measurement, zero arcs, unit weights. They
        # add nothing at the optimum and leave the others' estimates as without them.
        sums = np.zeros((N - 1, layout.arcs, 2))
        process_info = np.tile(np.eye(3), (N - 1, 1, 1))
        walk_info = np.ones(N - 1)
        for i, (s, L, v) in enumerate(zip(self.sums, self.process_info, self.walk, strict=True)):
            sums[i, : len(s)] = s
            process_info[i] = L
            walk_info[i] = 1.0 / max(v, self.walk_floor)
        measured = np.zeros((N, 3))
        measured[:k] = self.measured
        mask = np.zeros(N)
        mask[:k] = self.mask
        states = np.array(self.states + [self.states[-1]] * (N - k))
        params = layout.pack(
            self.radius,
            self.track,
            self.info,
            self.prior,
            self._prior_info,
            measured,
            mask,
            sums,
            process_info,
            walk_info,
        )
        try:
            out = call(np.concatenate([params, layout.join(states[:, :3], states[:, 3:])]))
            stats = call.stats()
        except RuntimeError as exc:  # an evaluation error inside CasADi: a failed solve
            out, stats = None, {"return_status": f"error: {exc}".splitlines()[0]}
        self.status = str(stats.get("return_status", "unknown"))
        self.iterations = int(stats.get("iter_count", 0))
        if out is None or not succeeded(stats) or not np.all(np.isfinite(out)):
            self.failures += 1
            return
        poses, parameters = layout.split(out[: layout.n_w])
        self.states = [np.concatenate([poses[i], parameters[i]]) for i in range(k)]
        self.x = self.states[-1].copy()


def _sqrt_information(cov: np.ndarray, floor: float | None = None) -> np.ndarray:
    """L with L'L = cov^-1, the eigenvalues of cov floored at ``floor`` (by default at 1e-12 of the largest,
    for round-off); NaN where cov is not finite (non-finite increments), which fails the solve."""
    if not np.all(np.isfinite(cov)):
        return np.full_like(cov, np.nan)
    values, vectors = np.linalg.eigh(0.5 * (cov + cov.T))
    if floor is None:
        floor = 1e-12 * max(float(values.max()), 1e-300)
    values = np.clip(values, floor, None)
    return vectors.T / np.sqrt(values)[:, None]
