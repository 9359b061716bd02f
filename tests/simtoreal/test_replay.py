"""nlmpc-mj replay: the gap of a noiseless log on its own robot is nil, that of a circle on a robot with a wider
track is the analytic heading lag; windows tile the log; bad input is one line, exit 2, nothing written."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rerun.chunk

from nlmpc_mj.cli import main
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP
from nlmpc_mj.config.schema import MismatchConfig
from nlmpc_mj.logs.log import RobotLog
from nlmpc_mj.logs.write import write_bag, write_csv, write_mcap
from nlmpc_mj.simtoreal.replay import replay
from nlmpc_mj.simtoreal.synthetic import Synthetic, generate, noiseless
from nlmpc_mj.simtoreal.windows import tile

SPEC = Synthetic(robot="turtlebot3_burger", duration=12.0)


def test_windows_tile_the_log_and_leave_out_a_short_tail():
    t = np.arange(0, 12.01, 0.05)
    windows = tile(t, 5.0)
    assert [(w.start, w.stop) for w in windows] == [(0, 100), (100, 200)]
    assert tile(t, 13.0) == []


WRITERS = {
    "csv": lambda path, log: write_csv(path / "log.csv", log),
    "sqlite3 bag": lambda path, log: write_bag(path / "bag", log, "sqlite3"),
    "mcap": lambda path, log: write_mcap(path / "log.mcap", log),
}


@pytest.mark.parametrize("fmt", WRITERS)
def test_a_noiseless_log_replayed_through_its_file_on_its_robot_has_no_gap(tmp_path, fmt):
    path = WRITERS[fmt](tmp_path, generate(noiseless(SPEC)))
    out = tmp_path / "out"
    assert main(["replay", str(path), "--robot", "turtlebot3_burger", "--out", str(out)]) == 0
    data = json.loads((out / "replay.json").read_text())
    for name in ("1 s", "5 s", "whole"):
        assert data["gaps"][name]["position_max"] < 1e-6
        assert data["gaps"][name]["heading_max"] < 1e-6
    assert data["gaps"]["1 s"]["windows"] == 12 and data["gaps"]["5 s"]["windows"] == 2
    assert {p.name for p in out.iterdir()} == {"replay.md", "replay.json", "replay.png", "recording.rrd"}
    entities = {str(chunk.entity_path) for chunk in rerun.chunk.RrdReader(out / "recording.rrd").store().stream()}
    overlaid = {"/xy/log", "/xy/simulation", "/xy/log_path", "/xy/simulation_path", "/xy/anchored"}
    assert overlaid | {f"/timeseries/{a}/{s}" for s in ("log", "simulation") for a in ("x", "y", "theta")} <= entities


def test_a_wider_track_lags_the_heading_of_a_circle_by_the_analytic_amount():
    # A circle logged by the nominal robot, replayed on one whose track is 5% wider: the same wheel speeds turn it
    # at w / 1.05, so after a window of T seconds at turn rate w the heading lags by w T (1 - 1 / 1.05).
    log = generate(noiseless(Synthetic(robot="turtlebot3_burger", drive="circle", duration=12.0)))
    result = replay(log, "turtlebot3_burger", MismatchConfig(track_width_scale=1.05), DEFAULT_TIMESTEP)
    assert log.w_cmd is not None
    w = float(log.w_cmd[-1])
    five = result.gaps[1]
    assert five.length == 5.0
    # the second window starts after the ramp: the turn rate is w throughout it
    assert five.heading[1] == pytest.approx(w * 5.0 * (1 - 1 / 1.05), rel=0.03)


def _csv_without_pose(path):
    t = np.arange(0, 6.0, 0.05)
    log = RobotLog("x", t, u_cmd=np.full_like(t, 0.1), w_cmd=np.zeros_like(t), left_angle=t * 3, right_angle=t * 3)
    return write_csv(path, log)


@pytest.mark.parametrize(
    "case",
    ["missing log", "no pose", "unknown robot", "bad mismatch key", "floor slope", "bad log option"],
)
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, case):
    log = tmp_path / "log.csv"
    if case == "no pose":
        _csv_without_pose(log)
    elif case != "missing log":
        write_csv(log, generate(noiseless(Synthetic(robot="turtlebot3_burger", duration=6.0))))
    argv = ["replay", str(log), "--robot", "turtlebot3_burger", "--out", str(tmp_path / "out")]
    if case == "unknown robot":
        argv[3] = "no_such_robot"
    if case == "bad mismatch key":
        argv += ["--set", "plant.mismatch.wheel_size=2"]
    if case == "bad log option":
        argv += ["--log-option", "pose_topc=/mocap"]
    if case == "floor slope":
        argv += ["--set", "plant.mismatch.floor_slope=2.0"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert not (tmp_path / "out").exists()
