"""The MHE: its odometry against odometry.integrate, the Kalman filter at rest, batch least squares on a full
window, the EKF for a window of one sample, and its errors and learnt scales on noisy drives."""

import math

import casadi as ca
import numpy as np
import pytest
from kalman import at_rest, drive_with_exact_measurements
from scipy.optimize import least_squares

from nlmpc_mj.config.schema import ESTIMATED_PARAMETERS, MheConfig
from nlmpc_mj.controllers.mhe_nlp import MheLayout, build_mhe, odometry
from nlmpc_mj.drive import wheel_increments
from nlmpc_mj.estimation.ekf import Ekf
from nlmpc_mj.estimation.mhe import Mhe
from nlmpc_mj.estimation.odometry import integrate, pieces

R, B, H = 0.035, 0.15, 0.002
SCALES = ESTIMATED_PARAMETERS


def test_its_odometry_is_integrate():
    """The CasADi arcs against :func:`integrate`: turns from zero (the series) to over a radian (sin/cos),
    with scales; also through the built NLP's nodes, from a packed parameter vector."""
    rng = np.random.default_rng(3)
    sums = np.vstack([[0.0, 0.0], [1.0, 1.0 + 1e-6], rng.normal(3.0, 2.0, (6, 2)), [-4.0, 9.0]])
    pose, scales = np.array([0.1, -0.2, 2.9]), np.array([1.02, 0.97, 1.1])
    P, S, sc = ca.SX.sym("pose", 3), ca.SX.sym("sums", len(sums), 2), ca.SX.sym("s", 3)
    f = ca.Function("f", [P, S, sc], [odometry(P, S, sc, R, B)])
    for n in range(1, len(sums) + 1):
        expected = integrate(pose, sums[:n], scales, R, B).pose
        assert np.asarray(f(pose, np.vstack([sums[:n], np.zeros((len(sums) - n, 2))]), scales)).ravel() == (
            pytest.approx(expected, abs=1e-13)
        )
    # Three samples, two intervals of up to three arcs (one zero-padded), unit weights, in the built NLP: the
    # poses integrate gives leave no process residual, and a millimetre off the last one leaves that millimetre.
    layout = MheLayout(3, 3, (0, 1, 2))
    problem = build_mhe(layout)
    arcs = np.stack([sums[:3], np.vstack([sums[3:5], np.zeros((1, 2))])])
    start = np.concatenate([pose, scales])
    params = layout.pack(
        R,
        B,
        np.ones(3),
        start,
        np.eye(6),
        np.zeros((3, 3)),
        np.zeros(3),
        arcs,
        np.tile(np.eye(3), (2, 1, 1)),
        np.ones(2),
    )
    first = integrate(pose, sums[:3], scales, R, B).pose
    poses = np.array([pose, first, integrate(first, sums[3:5], scales, R, B).pose])
    w = layout.join(poses, np.tile(scales, (3, 1)))
    assert np.asarray(problem.residual(w, params)).ravel() == pytest.approx(np.zeros(6 + 9 + 6 + 6), abs=1e-13)
    poses[2, 1] += 1e-3
    r = np.asarray(problem.residual(layout.join(poses, np.tile(scales, (3, 1))), params)).ravel()
    assert np.flatnonzero(r) == pytest.approx([6 + 9 + 6 + 1])  # interval 1's process residual, y
    assert r[6 + 9 + 6 + 1] == pytest.approx(1e-3, rel=1e-9)


def test_at_rest_it_is_the_kalman_filter_of_a_random_walk():
    """No motion, exact encoders: a linear model (F = I, Q the pose random walk). The window of 10 fills and
    then slides over 25 samples, so the arrival cost carries the rest: the estimate is the Kalman filter's,
    computed here by hand."""
    cfg = MheConfig(horizon=10, encoder_std=0.0, process_std=(0.01, 0.02, 0.03))
    mhe = Mhe(cfg, R, B, H, np.array([0.0, 0.0, 0.4]), gate=math.inf)
    for x, _ in at_rest(mhe, cfg, samples=25, steps=100, heading=0.4, h=H):
        assert mhe.pose == pytest.approx(x, abs=1e-9)
    assert mhe.failures == 0
    assert mhe.prior_cov.shape == (3, 3)


def test_at_rest_with_encoder_noise_it_is_the_ekf():
    """Encoder noise at rest: the pose covariance grows along the wheels' motion (the EKF's G), still linear."""
    cfg = MheConfig(horizon=10, encoder_std=0.3)
    pose0 = np.array([0.2, -0.1, 1.3])
    mhe, ekf = Mhe(cfg, R, B, H, pose0, gate=math.inf), Ekf(cfg, R, B, H, pose0, gate=math.inf)
    rng = np.random.default_rng(4)
    for _ in range(20):
        z = pose0 + rng.normal(0, 1, 3) * np.array(cfg.measurement_std)
        for f in (mhe, ekf):
            f.predict(np.zeros((2, 2)), np.array([10, 90]))
            f.correct(z)
        assert mhe.pose == pytest.approx(ekf.pose, abs=1e-9)


def _drive(samples: int, truth: np.ndarray, seed: int, encoder_std: float = 0.0, std=(0.005, 0.005, 0.01)):
    """A seeded drive: per sample of 100 plant steps a random held command, the true pose after it (the robot
    of scales ``truth``), the nominal encoders' increments with noise summed into two arcs (10 and 90 steps),
    and the measured pose."""
    rng = np.random.default_rng(seed)
    pose = np.array([-0.5, 0.5, 1.0])
    out = []
    for _ in range(samples):
        command = np.array([rng.uniform(-0.2, 0.5), rng.uniform(-1.5, 1.5)])
        inc = wheel_increments(np.repeat(command[None], 100, axis=0), R, B, H)
        pose = integrate(pose, pieces(inc, []), truth, R, B).pose
        read = inc + rng.normal(0.0, encoder_std * H, inc.shape)
        z = pose + rng.normal(0, 1, 3) * np.asarray(std)
        out.append((pieces(read, [10]), np.array([10, 90]), z, pose))
    return out


def _run(filter_, drive):
    poses = []
    for sums, steps, z, _ in drive:
        filter_.predict(sums, steps)
        filter_.correct(z)
        poses.append(filter_.pose)
    return np.array(poses)


def test_a_window_of_one_sample_is_the_ekf():
    """horizon = 1: the window is the arrival cost and one measurement, the arrival cost the EKF's prediction
    linearised at the last estimate, so the MHE is the EKF, scales and all, on a moving robot. Samples of one
    to five arcs (more than the window was built for, which rebuilds it)."""
    cfg = MheConfig(horizon=1, encoder_std=0.2, estimate=SCALES)
    drive = _drive(30, np.array([1.0, 1.1, 1.05]), seed=5, encoder_std=0.2)
    mhe, ekf = Mhe(cfg, R, B, H, drive[0][2], gate=math.inf), Ekf(cfg, R, B, H, drive[0][2], gate=math.inf)
    for i, (sums, _, z, _) in enumerate(drive):
        arcs = 1 + i % 5  # the sample's wheel sums spread over this many arcs
        split = np.repeat(sums.sum(axis=0)[None] / arcs, arcs, axis=0)
        steps = np.diff(np.linspace(0, 100, arcs + 1).round())
        for f in (mhe, ekf):
            f.predict(split, steps)
            f.correct(z)
        assert mhe.pose == pytest.approx(ekf.pose, abs=1e-8)
        assert mhe.scales == pytest.approx(ekf.scales, abs=1e-8)
    assert mhe.failures == 0


def test_a_full_window_is_the_batch_least_squares():
    """A window as long as the run (full information), moving, the three scales and their random walk: the
    estimate is the batch least squares, solved here independently by SciPy over all poses and parameters
    with odometry.integrate, to the MHE's stopping tolerance (a gradient of 1e-3: steps of 1e-8 m, 1e-6)."""
    std = np.array([0.005, 0.005, 0.01])
    cfg = MheConfig(horizon=10, encoder_std=0.0, estimate=SCALES, parameter_std=0.02, measurement_std=tuple(std))
    drive = _drive(9, np.array([1.0, 1.1, 1.0]), seed=6)
    x0 = drive[0][2]
    mhe = Mhe(cfg, R, B, H, x0, gate=math.inf)
    _run(mhe, drive)
    k = len(drive) + 1  # the first node is the prior's, without a measurement
    prior = np.concatenate([x0, np.ones(3)])
    prior_std = np.concatenate([cfg.initial_std, [cfg.initial_parameter_std] * 3])
    step_std = np.sqrt(np.square(cfg.process_std) * 100 * H)
    walk_std = cfg.parameter_std * np.sqrt(100 * H)

    def residuals(v):
        s = v.reshape(k, 6)
        r = [(s[0] - prior) / prior_std]
        for i, (sums, _, z, _) in enumerate(drive):
            moved = integrate(s[i, :3], sums, s[i, 3:], R, B).pose
            r += [(s[i + 1, :3] - moved) / step_std, (s[i + 1, 3:] - s[i, 3:]) / walk_std, (z - s[i + 1, :3]) / std]
        return np.concatenate(r)

    batch = least_squares(residuals, np.tile(prior, k), xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
    last = batch.x.reshape(k, 6)[-1]
    assert mhe.pose == pytest.approx(last[:3], abs=1e-7)
    assert mhe.scales == pytest.approx(last[3:], abs=1e-6)
    assert np.abs(last[3:] - 1.0).max() > 1e-2  # the scales moved: the test sees them


def _rms(errors):
    return float(np.sqrt(np.mean(np.sum(np.square(errors[:, :2]), axis=1))))


def test_on_a_noisy_drive_it_beats_the_measurement_as_the_ekf_does():
    """A 60-sample drive with encoder noise and the default measurement noise: position error (RMS, after the
    first 10 samples) below the raw measurement's, and within 5% of the EKF's."""
    cfg = MheConfig(horizon=10, encoder_std=0.1)
    drive = _drive(60, np.ones(3), seed=7, encoder_std=0.1)
    truth = np.array([d[3] for d in drive])
    raw = np.array([d[2] for d in drive]) - truth
    mhe = _run(Mhe(cfg, R, B, H, drive[0][2]), drive) - truth
    ekf = _run(Ekf(cfg, R, B, H, drive[0][2], gate=math.inf), drive) - truth
    assert _rms(mhe[10:]) < 0.6 * _rms(raw[10:])
    assert _rms(mhe[10:]) <= 1.05 * _rms(ekf[10:])


def test_it_learns_a_larger_right_wheel():
    """The three scales estimated, a robot whose right wheel is 10% larger, noisy pose and encoders: the right
    scale ends within 2% of 1.1 (the others near 1)."""
    cfg = MheConfig(horizon=10, encoder_std=0.1, estimate=SCALES)
    drive = _drive(150, np.array([1.0, 1.1, 1.0]), seed=8, encoder_std=0.1)
    mhe = Mhe(cfg, R, B, H, drive[0][2])
    _run(mhe, drive)
    assert mhe.scales[1] == pytest.approx(1.1, rel=0.02)
    assert mhe.scales[[0, 2]] == pytest.approx([1.0, 1.0], abs=0.02)
    assert mhe.failures == 0


def test_a_failed_solve_keeps_the_dead_reckoned_estimate_and_is_counted():
    """A solve that raises inside CasADi: the estimate is the previous one dead-reckoned, the failure is
    counted, and the next solve goes on from the window."""
    cfg = MheConfig(horizon=10)
    drive = _drive(16, np.ones(3), seed=9)
    mhe = Mhe(cfg, R, B, H, drive[0][2])
    _run(mhe, drive[:12])
    before = mhe.pose

    class Failing:
        def __call__(self, z):
            raise RuntimeError("Error in Function::call for 'mhe_sample': return code 1")

    working, mhe._call = mhe._call, Failing()
    sums, steps, z, _ = drive[12]
    mhe.predict(sums, steps)
    mhe.correct(z)
    assert mhe.failures == 1
    assert mhe.status.startswith("error:")
    assert mhe.pose == pytest.approx(integrate(before, sums, np.ones(3), R, B).pose, abs=1e-15)
    mhe._call = working
    _run(mhe, drive[13:])
    assert mhe.failures == 1
    assert np.linalg.norm(mhe.pose[:2] - drive[-1][3][:2]) < 0.02


def test_samples_with_no_time_between_them_are_the_ekf_within_the_floor():
    """The observer's first samples under an assumed delay fuse measurements of one instant (no increments,
    no predict): the EKF fuses them with no process noise; the MHE gives such an interval the noise floor
    (FLOOR times the measurement std, 5 micrometres here), so it agrees to a few micrometres; then, driving
    on, the two stay within a tenth of the measurement noise of each other (the MHE relinearises its window:
    on a moving robot it is not the EKF), without a failure."""
    cfg = MheConfig(horizon=10, encoder_std=0.1)
    drive = _drive(20, np.ones(3), seed=10, encoder_std=0.1)
    mhe, ekf = Mhe(cfg, R, B, H, drive[0][2], gate=math.inf), Ekf(cfg, R, B, H, drive[0][2], gate=math.inf)
    rng = np.random.default_rng(11)
    for _ in range(4):
        z = drive[0][2] + rng.normal(0, 1, 3) * np.array(cfg.measurement_std)
        for f in (mhe, ekf):
            f.predict(np.zeros((0, 2)), np.array([0]))
            f.correct(z)
        assert mhe.pose == pytest.approx(ekf.pose, abs=2e-5)
    assert np.abs(mhe.pose - drive[0][2]).max() > 1e-3  # the fused measurements moved it
    gap = np.abs(_run(mhe, drive) - _run(ekf, drive)).max(axis=0)
    assert np.all(gap < 0.1 * np.array(cfg.measurement_std))
    assert mhe.failures == 0


def test_scales_without_a_random_walk_are_one_set_for_the_window():
    """parameter_std = 0 (the scales do not walk): one set of scales for the window. The EKF's test of exact
    measurements of a robot with a 10% larger right wheel and a 5% wider track: the estimates converge to
    the truth (sL stays 1)."""
    cfg = MheConfig(measurement_std=(1e-4, 1e-4, 1e-4), estimate=SCALES, parameter_std=0.0)
    truth = np.array([1.0, 1.1, 1.05])
    mhe = drive_with_exact_measurements(Mhe(cfg, R, B, H, np.zeros(3)), truth, R, B, H)
    assert mhe.scales == pytest.approx(truth, abs=2e-3)
    assert mhe.failures == 0


def test_a_measurement_that_is_not_finite_is_not_fused():
    """A NaN measured pose: the sample is odometry alone (the dead-reckoned estimate), not a failure; the next
    measurements are fused as before."""
    cfg = MheConfig(horizon=10)
    drive = _drive(14, np.ones(3), seed=12)
    mhe = Mhe(cfg, R, B, H, drive[0][2])
    _run(mhe, drive[:6])
    before = mhe.pose
    sums, steps, _, _ = drive[6]
    mhe.predict(sums, steps)
    mhe.correct(np.array([np.nan, 0.0, 0.0]))
    assert mhe.failures == 0
    assert mhe.pose == pytest.approx(integrate(before, sums, np.ones(3), R, B).pose, abs=1e-6)
    _run(mhe, drive[7:])
    assert np.all(np.isfinite(mhe.pose))
    assert np.linalg.norm(mhe.pose[:2] - drive[-1][3][:2]) < 0.02


def test_increments_that_are_not_finite_fail_solves_without_raising():
    """A NaN wheel increment (a broken encoder): the solves whose window holds it fail and are counted, and
    nothing raises, also when that sample leaves the window into the arrival cost."""
    cfg = MheConfig(horizon=10)
    drive = _drive(16, np.ones(3), seed=13)
    mhe = Mhe(cfg, R, B, H, drive[0][2])
    _run(mhe, drive[:3])
    mhe.predict(np.full((1, 2), np.nan), np.array([100]))
    mhe.correct(drive[3][2])
    assert mhe.failures == 1
    _run(mhe, drive[4:])
    assert mhe.failures == mhe.solves - 3


def test_the_slip_gate_keeps_a_spinning_wheel_out_of_the_scales():
    """Wheels that spin in place (encoders turn, the robot does not): the gate keeps the MHE's pose nearer the
    measurement and its scales nearer 1 than without it (here 28 mm and 0.50 off, against 37 mm and 0.73)."""
    cfg = MheConfig(horizon=5, estimate=("wheel_radius_left_scale", "wheel_radius_right_scale"))
    found = {}
    for gate in (None, math.inf):
        mhe = Mhe(cfg, R, B, H, np.zeros(3)) if gate is None else Mhe(cfg, R, B, H, np.zeros(3), gate=gate)
        for _ in range(5):
            mhe.predict(np.array([[2.0, 2.0]]), np.array([100]))
            mhe.correct(np.zeros(3))
        found[gate] = (float(np.abs(mhe.pose[:2]).max()), float(np.abs(mhe.scales[:2] - 1.0).max()))
    assert found[None][0] < 0.8 * found[math.inf][0]
    assert found[None][1] < 0.8 * found[math.inf][1]
