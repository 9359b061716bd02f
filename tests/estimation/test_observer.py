"""The observer in the closed loop: delay compensation against the undelayed loop, the EKF against the raw
measurement, and adaptation against the truth (kinematic plant, where the truth is exact)."""

import numpy as np
import pytest

from nlmpc_mj import load_config, run_experiment

NOISE = ["plant.mismatch.sensor_noise_std=[0.005, 0.005, 0.01]"]
EKF = ['estimator.type="ekf"']


def kinematic_fig07(*overrides):
    return run_experiment(load_config("paper/fig07_exponential", ["duration=4.0", *overrides]))


def test_delay_compensation_recovers_the_undelayed_loop():
    """A pure 0.1 s measurement delay, no noise, on the exact unicycle: predicted forward with the inputs
    already sent, the delayed measurement is the present pose, so the closed loop is the undelayed one."""
    undelayed = kinematic_fig07()
    delayed = kinematic_fig07("plant.mismatch.measurement_delay=0.1")
    compensated = kinematic_fig07(
        "plant.mismatch.measurement_delay=0.1", "controller.delay_compensation=true", "controller.assumed_delay=0.1"
    )
    gap = np.abs(compensated.poses - undelayed.poses).max()
    assert gap < 1e-6
    assert np.abs(delayed.poses - undelayed.poses).max() > 1000 * gap
    est = compensated.metrics["estimation"]
    assert est["position_rms"] < 1e-6 < est["measured_position_rms"]


def test_the_ekf_is_closer_to_the_truth_than_the_measurement():
    run = kinematic_fig07(*NOISE, *EKF)
    est = run.metrics["estimation"]
    assert est["position_rms"] < 0.7 * est["measured_position_rms"]
    assert est["heading_rms"] < 0.7 * est["measured_heading_rms"]
    assert est["measured_position_rms"] == pytest.approx(0.005 * np.sqrt(np.pi / 2), rel=0.3)  # Rayleigh mean


def test_adaptation_converges_to_the_true_scales():
    """A 10% larger right wheel on the exact plant, the three scales estimated: the estimates converge to
    the truth (the prior holds the direction a steady turn cannot tell apart)."""
    run = run_experiment(
        load_config(
            "paper/fig11_tracking_exponential",
            [
                "plant.mismatch.wheel_radius_right_scale=1.1",
                *EKF,
                'estimator.estimate=["wheel_radius_left_scale", "wheel_radius_right_scale", "track_width_scale"]',
            ],
        )
    )
    final = run.metrics["estimation"]["estimated_parameters"]
    assert final["wheel_radius_right_scale"] == pytest.approx(1.1, rel=0.02)
    assert final["wheel_radius_left_scale"] == pytest.approx(1.0, rel=0.02)
    assert final["track_width_scale"] == pytest.approx(1.0, rel=0.02)


def test_with_measured_computation_delay_it_plans_from_where_the_input_applies():
    """After a solve of 0.05 s, the next state is predicted on over 0.05 s with the input that holds
    meanwhile: the exact unicycle arc of that input from the delay-compensated pose."""
    from nlmpc_mj.estimation.observer import Observer
    from nlmpc_mj.unicycle import exact_step_scalar as arc

    cfg = load_config(
        "paper/fig07_exponential",
        [
            "plant.mismatch.computation_delay='measured'",
            "controller.delay_compensation=true",
            "controller.assumed_delay=0.0",
        ],
    )
    observer = Observer(cfg, 0.035, 0.15)
    pose = np.array([0.1, 0.2, 0.3])
    first = observer.update(0, pose, np.zeros((0, 2)))
    assert first.state == pytest.approx(pose)  # no solve yet: nothing to predict over
    observer.sent(np.array([0.5, 1.0]), 0, 0.05)
    later = observer.update(200, pose, np.zeros((200, 2)))
    assert later.state == pytest.approx(arc(pose, np.array([0.5, 1.0]), 0.05), abs=1e-12)


def test_a_measurement_odometry_cannot_explain_moves_the_pose_not_the_scales():
    """Wheels that spin in place (slip: encoders turn, the robot does not): the gated EKF follows the
    measurement and leaves the scale estimates near where they were."""
    from nlmpc_mj.config.schema import EkfConfig
    from nlmpc_mj.estimation.ekf import Ekf

    cfg = EkfConfig(estimate=("wheel_radius_left_scale", "wheel_radius_right_scale"))
    ekf = Ekf(cfg, 0.035, 0.15, 0.002, np.zeros(3))
    for _ in range(5):
        ekf.predict(np.array([[2.0, 2.0]]), np.array([100]))  # 7 cm of wheel travel per sample...
        ekf.correct(np.zeros(3))  # ...and the robot stays put
    assert np.abs(ekf.pose[:2]).max() < 0.02
    assert np.abs(ekf.scales[:2] - 1.0).max() < 0.15  # ungated: 0.27, and the pose 37 mm off


def test_the_observer_keeps_the_delays_worth_of_data_not_the_runs():
    """After a long run the observer holds the increments and commands since the filter's time only."""
    from nlmpc_mj.estimation.observer import Observer

    cfg = load_config(
        "paper/fig07_exponential",
        ['estimator.type="ekf"', "controller.delay_compensation=true", "controller.assumed_delay=0.05"],
    )
    observer = Observer(cfg, 0.035, 0.15)
    every = round(cfg.controller.dt / cfg.plant.timestep)
    for k in range(500):
        observer.update(k * every, np.zeros(3), np.zeros((every if k else 0, 2)))
        observer.sent(np.array([0.1, 0.0]), k * every, 0.0)
    assert len(observer.increments) == round(0.05 / cfg.plant.timestep)
    assert len(observer.commands) <= 2


@pytest.mark.parametrize("kind", ["ekf", "mhe"])
def test_on_the_skidding_robot_the_estimate_beats_the_measurement(kind):
    """fig. 7 in MuJoCo with noise and a 0.05 s delay (the wheels slip in its first second): the pose the
    controller is given is closer to the truth than the raw measurement (RMS over the samples)."""
    est = run_experiment(load_config(f"remedies/fig07_noise_delay_{kind}", ["duration=4.0"])).metrics["estimation"]
    assert est["position_rms"] < 0.8 * est["measured_position_rms"]
