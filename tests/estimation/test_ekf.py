"""The EKF: against the Kalman filter on a linear case, and the scales it adapts against the truth."""

import numpy as np
import pytest
from kalman import at_rest, drive_with_exact_measurements

from nlmpc_mj.config.schema import EkfConfig
from nlmpc_mj.estimation.ekf import Ekf

R, B, H = 0.035, 0.15, 0.002


def test_at_rest_it_is_the_kalman_filter_of_a_random_walk():
    """No motion and exact encoders: the model is linear (F = I, Q the pose random walk), and the EKF's
    estimate and covariance are the Kalman filter's, computed here by hand."""
    cfg = EkfConfig(encoder_std=0.0, process_std=(0.01, 0.02, 0.03))
    ekf = Ekf(cfg, R, B, H, np.array([0.0, 0.0, 0.4]))
    *_, (x, P) = at_rest(ekf, cfg, samples=20, steps=100, heading=0.4, h=H)
    assert ekf.pose == pytest.approx(x, abs=1e-12)
    covariance = ekf.P
    assert covariance == pytest.approx(P, rel=1e-9, abs=1e-15)


def test_encoder_noise_grows_the_covariance_along_the_wheels_motion():
    """At rest, one prediction over n steps adds n (encoder_std h)^2 per wheel: a wheel increment phi moves
    the chassis r phi / 2 along the heading and turns it by -+ r phi / b."""
    cfg = EkfConfig(encoder_std=0.2, process_std=(0.0, 0.0, 0.0))
    th, n = 0.4, 100
    ekf = Ekf(cfg, R, B, H, np.array([0.0, 0.0, th]))
    before = ekf.P.copy()
    ekf.predict(np.zeros((1, 2)), np.array([n]))
    var = n * (0.2 * H) ** 2
    g_left = np.array([0.5 * R * np.cos(th), 0.5 * R * np.sin(th), -R / B])
    g_right = np.array([0.5 * R * np.cos(th), 0.5 * R * np.sin(th), R / B])
    expected = var * (np.outer(g_left, g_left) + np.outer(g_right, g_right))
    assert ekf.P - before == pytest.approx(expected, rel=1e-12, abs=1e-18)


def test_it_learns_the_scales_of_a_robot_whose_wheels_differ():
    """Exact pose measurements of a robot with a 10% larger right wheel and a 5% wider track, odometry from
    its nominal encoders: the estimates converge to 1.1 and 1.05 (sL stays 1)."""
    cfg = EkfConfig(
        measurement_std=(1e-4, 1e-4, 1e-4),
        estimate=("wheel_radius_left_scale", "wheel_radius_right_scale", "track_width_scale"),
        parameter_std=0.0,
    )
    truth = np.array([1.0, 1.1, 1.05])
    ekf = drive_with_exact_measurements(Ekf(cfg, R, B, H, np.zeros(3)), truth, R, B, H)
    assert ekf.scales == pytest.approx(truth, abs=2e-3)


def test_a_broken_reading_is_skipped_not_raised():
    """A NaN measurement is not fused and NaN encoder sums are no motion: the estimate stays finite."""
    ekf = Ekf(EkfConfig(), R, B, H, np.zeros(3))
    ekf.predict(np.full((1, 2), np.nan), np.array([100]))
    ekf.correct(np.array([np.nan, 0.0, 0.0]))
    assert np.all(np.isfinite(ekf.pose)) and np.all(np.isfinite(ekf.P))
    assert ekf.pose == pytest.approx(np.zeros(3))
