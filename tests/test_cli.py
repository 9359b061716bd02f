"""The command line, as a user runs it: outputs, bad input (exit 2, one line, nothing written)."""

import csv
import json
import os
import subprocess
import sys
import tomllib

import numpy as np
import pytest
from paths import EXPERIMENTS, PAPER

from nlmpc_mj.cli import main
from nlmpc_mj.config.experiments import list_experiments
from nlmpc_mj.outputs.files import TRAJECTORY_COLUMNS


def cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", *args], cwd=cwd, capture_output=True, text=True, timeout=120
    )


def test_run_default_is_fig07_in_mujoco_and_writes_metrics_trajectory_and_figure(tmp_path):
    proc = cli("run", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "runs" / "mujoco_fig07_exponential"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["plant"]["type"] == "mujoco"
    assert metrics["config"]["controller"]["weight_growth"] == 2.0
    assert metrics["final_position_error"] < 0.02
    assert metrics["steps"] == 50 and metrics["status"] == "completed"
    for key in (
        "integrated_error",
        "final_state",
        "final_heading_error",
        "settling_time",
        "solve_time_ms",
        "solver_failures",
        "max_abs_input",
        "input_bound_violations",
        "real_time_factor",
        "wheel_slip",
        "max_roll",
        "max_pitch",
        "tipped",
        "physics_warnings",
        "physics_messages",
        "warnings",
        "command_tracking_rms",
    ):
        assert key in metrics
    assert metrics["warnings"] == {"solver": {}, "physics": {}}
    assert "warning" not in proc.stderr.lower() and not (tmp_path / "MUJOCO_LOG.TXT").exists()
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0] == TRAJECTORY_COLUMNS and len(rows) == 51
    assert (out / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_kinematic_run_trajectory_is_consistent_with_the_final_state(tmp_path):
    proc = cli("run", "paper/fig07_exponential", "--out", "k", "--no-figure", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "k" / "metrics.json").read_text())
    rows = list(csv.reader((tmp_path / "k" / "trajectory.csv").open()))
    # The last row's state advanced by its held input reproduces the final state (ideal plant).
    from nlmpc_mj import unicycle

    last = np.array(rows[-1][1:6], dtype=float)
    np.testing.assert_allclose(unicycle.exact_step(last[:3], last[3:5], 0.2), metrics["final_state"], atol=1e-9)


def test_set_and_out(tmp_path):
    proc = cli(
        "run",
        str(PAPER / "fig05_constant.toml"),
        "--out",
        "o",
        "--set",
        "controller.weight_growth=2.0",
        "--no-figure",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["config"]["controller"]["weight_growth"] == 2.0
    assert metrics["final_position_error"] < 0.01  # fig 5 with exponential weights is fig 7
    assert not (tmp_path / "o" / "figure.png").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["run", "missing.toml"], "error: missing.toml: file not found"),
        (
            ["run", "paper/fig7"],
            "error: paper/fig7: no such file or experiment name; close experiment names: paper/fig07",
        ),
        (
            ["run", str(PAPER / "fig07_exponential.toml"), "--set", "controller.bogus=1"],
            "error: --set controller.bogus=1: unknown key; valid keys: P, Q, R",
        ),
        (
            ["run", str(PAPER / "fig07_exponential.toml"), "--set", "controller.prediction_horizon=0"],
            "error: --set controller.prediction_horizon=0: must be >= 1",
        ),
        (
            ["run", str(PAPER / "fig07_exponential.toml"), "--set", "controller.dt=nan"],
            "error: --set controller.dt=nan: must be finite",
        ),
        (["run", "--set", "duration=-1"], "error: --set duration=-1: must be > 0"),
        (["run", "--set", "nonsense"], "error: --set nonsense: expected KEY=VALUE"),
        (
            ["run", "--set", 'requirements.reach="eventually[0,5](distance < 0.05)"'],
            "error: --set requirements.reach=\"eventually[0,5](distance < 0.05)\": unknown signal 'distance'",
        ),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, expected):
    proc = cli(*args, "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert proc.stderr.startswith(expected), proc.stderr
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere; covered by the file case")
def test_unwritable_output_dir(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    assert main(["run", "--out", str(ro / "x")]) == 2


def test_output_path_that_is_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["run", "--out", str(tmp_path / "file" / "sub")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert (tmp_path / "file").read_text() == "x"


def test_list_names_every_experiment_file_and_sweep_file(capsys):
    """Every TOML under experiments/, once: experiments first, then the sweep files (those naming a base)."""
    assert main(["list"]) == 0
    experiments, sweeps = capsys.readouterr().out.split("\nSweep files")
    listed = {line.split()[0] for line in experiments.splitlines() if line}
    swept = {line.split()[0] for line in sweeps.splitlines()[1:] if line}
    on_disk = {str(p.relative_to(EXPERIMENTS).with_suffix("")) for p in EXPERIMENTS.rglob("*.toml")}
    assert listed | swept == on_disk and not listed & swept
    assert set(list_experiments()) == listed
    assert "robustness/track_width" in swept and "paper/fig07_exponential" in listed
    for name in swept:
        assert "base" in tomllib.loads((EXPERIMENTS / f"{name}.toml").read_text())


def test_run_by_experiment_name(tmp_path):
    proc = cli("run", "fig04_astolfi", "--out", "a", "--no-figure", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["config"]["controller"]["type"] == "astolfi"


def test_version_names_nlmpc_mj_and_its_libraries(capsys):
    import importlib.metadata
    import platform

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.splitlines() == [out.strip()]
    assert out.startswith(f"nlmpc-mj {importlib.metadata.version('nlmpc-mj')} ")
    for dist in ("mujoco", "casadi", "numpy", "rerun-sdk"):
        assert f"{dist} {importlib.metadata.version(dist)}" in out
    assert f"Python {platform.python_version()}" in out


def test_a_reader_that_goes_away_is_not_an_error():
    """`nlmpc-mj list | head -1`: the pipe closes before the list is written; no traceback, exit 0."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "nlmpc_mj.cli", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the child has written anything: its write gets EPIPE
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0, stderr
    assert "Traceback" not in stderr and "BrokenPipe" not in stderr


@pytest.mark.parametrize("given", ["robustness/track_width", "experiments/robustness/track_width.toml"])
def test_a_sweep_file_given_to_run_says_so(given, capsys, monkeypatch):
    from paths import ROOT

    monkeypatch.chdir(ROOT)
    assert main(["run", given]) == 2
    assert (
        capsys.readouterr().err
        == f"error: {given}: is a sweep file, not an experiment: run it with nlmpc-mj sweep {given}\n"
    )
