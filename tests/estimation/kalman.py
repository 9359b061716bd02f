"""The Kalman filter of a pose at rest (F = I, Q a random walk), written out, for the filters' tests."""

import numpy as np


def at_rest(estimator, cfg, samples: int, steps: int, heading: float, h: float, seed: int = 0):
    """Feed ``estimator`` (an Ekf or Mhe built at [0, 0, heading]) ``samples`` noisy measurements of that
    pose, ``steps`` plant steps of ``h`` [s] apart with exact encoders at rest, and yield after each sample
    the Kalman filter's estimate and covariance for the same measurements."""
    Q = np.diag(np.square(cfg.process_std) * steps * h)
    Rm = np.diag(np.square(cfg.measurement_std))
    pose = np.array([0.0, 0.0, heading])
    x, P = pose.copy(), np.diag(np.square(cfg.initial_std))
    rng = np.random.default_rng(seed)
    for _ in range(samples):
        z = pose + rng.normal(0, 1, 3) * np.array(cfg.measurement_std)
        estimator.predict(np.zeros((1, 2)), np.array([steps]))
        estimator.correct(z)
        P = P + Q
        K = P @ np.linalg.inv(P + Rm)
        x = x + K @ (z - x)
        P = (np.eye(3) - K) @ P
        yield x, P


def drive_with_exact_measurements(estimator, truth, radius: float, track: float, h: float, samples: int = 200):
    """Drive a robot of scales ``truth`` with random held commands (100 steps of ``h`` each), its nominal
    encoders into ``estimator`` and its exact pose as the measurement; return the estimator."""
    from nlmpc_mj.drive import wheel_increments
    from nlmpc_mj.estimation.odometry import integrate, pieces

    pose = np.zeros(3)
    rng = np.random.default_rng(2)
    for _ in range(samples):
        command = np.array([rng.uniform(-0.3, 0.5), rng.uniform(-2, 2)])
        sums = pieces(wheel_increments(np.repeat(command[None], 100, axis=0), radius, track, h), [])
        pose = integrate(pose, sums, truth, radius, track).pose
        estimator.predict(sums, np.array([100]))
        estimator.correct(pose)
    return estimator
