"""simtoreal.fit and nlmpc-mj calibrate: intervals against linear regression's, a collinear parameter flagged,
known perturbations recovered from a short synthetic log, kv of a fast loop reported not identifiable, the
calibrated MJCF as plant.robot, and bad input."""

from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np
import pytest

from nlmpc_mj import load_config, robot
from nlmpc_mj.cli import main
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP
from nlmpc_mj.config.schema import MismatchConfig
from nlmpc_mj.logs.write import write_bag, write_csv
from nlmpc_mj.simtoreal import fit, outputs
from nlmpc_mj.simtoreal.openloop import wheel_targets
from nlmpc_mj.simtoreal.replay import replay
from nlmpc_mj.simtoreal.residual import Problem
from nlmpc_mj.simtoreal.synthetic import Synthetic, generate

TRUE = MismatchConfig(wheel_radius_left_scale=1.03, track_width_scale=1.05)
ROBOT = "turtlebot3_burger"


def test_intervals_are_linear_regressions():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 3))
    y = X @ [1.0, -2.0, 0.5] + rng.normal(0.0, 0.1, 200)
    b = np.linalg.lstsq(X, y, rcond=None)[0]
    r = y - X @ b
    half, vif, _ = fit.intervals(X, r)
    s2 = r @ r / (200 - 3)
    expected = 1.959963984540054 * np.sqrt(np.diag(np.linalg.inv(X.T @ X)) * s2)
    np.testing.assert_allclose(half, expected, rtol=1e-9)
    # variance inflation: 1 / (1 - R^2) of each column regressed on the others
    for i in range(3):
        others = np.delete(X, i, axis=1)
        fitted = others @ np.linalg.lstsq(others, X[:, i], rcond=None)[0]
        r2 = 1 - np.sum((X[:, i] - fitted) ** 2) / np.sum(X[:, i] ** 2)  # no intercept, as the Jacobian has none
        assert vif[i] == pytest.approx(1 / (1 - r2), rel=1e-9)


@pytest.fixture(scope="module")
def fitted():
    log = generate(Synthetic(robot=ROBOT, mismatch=TRUE, duration=30.0, seed=1))
    keys = ("wheel_radius_left_scale", "wheel_radius_right_scale", "track_width_scale", "actuator_kv_scale")
    problem = Problem(ROBOT, MismatchConfig(), DEFAULT_TIMESTEP, log, 4.0, keys)
    return fit.calibrate(problem)


def test_known_perturbations_are_recovered_from_a_short_noisy_log(fitted):
    by_key = {e.key: e for e in fitted.estimates}
    for key, true in (
        ("wheel_radius_left_scale", 1.03),
        ("wheel_radius_right_scale", 1.0),
        ("track_width_scale", 1.05),
    ):
        e = by_key[key]
        assert e.identifiable
        assert e.value == pytest.approx(true, abs=0.015)  # 30 s, half the benchmark's 60 s: 1.5%, not 1%
        assert e.ci95 is not None and e.ci95[0] < e.value < e.ci95[1]
    assert fitted.after["heading"] < fitted.before["heading"]


def test_kv_of_a_fast_loop_at_20_hz_is_not_identifiable(fitted):
    kv = next(e for e in fitted.estimates if e.key == "actuator_kv_scale")
    assert not kv.identifiable and kv.value is None and kv.ci95 is None
    assert fitted.time_constant < fit.LOOP_SAMPLES * 0.05


def test_a_parameter_collinear_with_another_is_flagged():
    # Two columns that move the residual alike (a radius and its copy): neither is determined.
    rng = np.random.default_rng(1)
    a = rng.normal(size=100)
    J = np.column_stack([a, a + 1e-4 * rng.normal(size=100), rng.normal(size=100)])
    _, vif, _ = fit.intervals(J, rng.normal(size=100))
    assert vif[0] > fit.VIF_LIMIT and vif[1] > fit.VIF_LIMIT and vif[2] < 2


def test_the_calibrated_mjcf_drives_as_the_robot_with_the_mismatch(tmp_path, fitted):
    path = tmp_path / outputs.MJCF_FILE
    path.write_text(outputs.calibrated_mjcf(ROBOT, fitted.mismatch))
    assert outputs.check_calibrated(path) == "passed"
    rest = tomllib.loads(outputs.residual_toml(fitted, "test"))["plant"]["mismatch"]
    cfg = load_config("x", ['plant.type="mujoco"', f'plant.robot="{path}"',
                            *(f"plant.mismatch.{k}={v!r}" for k, v in rest.items())], text="")  # fmt: skip
    log = generate(Synthetic(robot=ROBOT, mismatch=TRUE, duration=12.0, seed=2))
    # as wheel commands: the calibrated robot's firmware would map (u, w) through its own, calibrated, geometry
    left, right = wheel_targets(log, robot.describe(ROBOT)).T
    log = dataclasses.replace(log, u_cmd=None, w_cmd=None, left_cmd=left, right_cmd=right)
    with_file = replay(log, cfg.plant.robot, cfg.plant.mismatch, DEFAULT_TIMESTEP)
    with_mismatch = replay(log, ROBOT, fitted.mismatch, DEFAULT_TIMESTEP)
    # the same robot but for its castor's seat (lowered in the file, reached by pitching in the plant)
    assert np.abs(with_file.motion.pose - with_mismatch.motion.pose)[:, :2].max() < 2e-3


def test_calibrate_reads_a_bag_and_writes_its_outputs_on_two_workers(tmp_path):
    wider = MismatchConfig(track_width_scale=1.05)  # the one parameter fitted is the one perturbed
    bag = write_bag(tmp_path / "bag", generate(Synthetic(robot=ROBOT, mismatch=wider, duration=8.0, seed=3)), "mcap")
    out = tmp_path / "out"
    argv = ["calibrate", str(bag), "--robot", ROBOT, "--params", "track_width_scale"]
    assert main([*argv, "--workers", "2", "--out", str(out)]) == 0
    data = json.loads((out / "calibration.json").read_text())
    p = data["parameters"]["track_width_scale"]
    assert p["identifiable"] and p["ci95"][0] < p["value"] < p["ci95"][1]
    assert p["value"] == pytest.approx(1.05, abs=0.02)
    assert data["robot_checks"] == "passed"
    table = tomllib.loads((out / outputs.MISMATCH_FILE).read_text())
    assert table["plant"]["mismatch"] == {"track_width_scale": pytest.approx(p["value"])}


@pytest.mark.parametrize(
    "extra", [["--params", "wheel_size"], ["--params", "track_width_scale,track_width_scale"], ["--workers", "0"]]
)
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, extra):
    write_csv(tmp_path / "log.csv", generate(Synthetic(robot=ROBOT, duration=5.0)))
    argv = ["calibrate", str(tmp_path / "log.csv"), "--robot", ROBOT, "--out", str(tmp_path / "out"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_a_log_shorter_than_a_window_is_bad_input(tmp_path, capsys):
    write_csv(tmp_path / "log.csv", generate(Synthetic(robot=ROBOT, duration=2.0)))
    argv = ["calibrate", str(tmp_path / "log.csv"), "--robot", ROBOT, "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert "shorter than one 4 s window" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
