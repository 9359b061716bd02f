"""Running sweeps: the same results whatever the workers or the cluster, resume, failures as rows,
recordings of failed trials, the sweep command line."""

import csv
import json
import os
import time

import pytest
from sweeps import SWEEP, Inline, comparable, run, sweep_command

import nlmpc_mj.robustness.runner as runner
from nlmpc_mj.errors import OutputError
from nlmpc_mj.robustness.runner import executor, read_results, run_sweep, run_trial
from nlmpc_mj.robustness.spec import load_sweep, trials


def test_one_and_two_workers_give_the_same_results_and_resume_completes_a_partial_run(tmp_path):
    """A replicated sweep (2 replicates of every point and draw)."""
    path = tmp_path / "replicated.toml"
    path.write_text(SWEEP.replace("seed = 3", "seed = 3\nreplicates = 2"))
    sweep = load_sweep(path)
    with executor(1) as pool:
        one = run(sweep, pool, tmp_path / "one.csv")
    with executor(2) as pool:
        two = run(sweep, pool, tmp_path / "two.csv")
        assert comparable(one) == comparable(two)
        assert len(one) == 16 and {r["status"] for r in one} == {"completed"}
        assert sorted({r["replicate"] for r in one}) == [0, 1]
        assert len({r["initial_state"] for r in one}) == 8  # 4 points x 2 replicates, shared by controllers
        # resume: keep the header and 3 finished rows, run the rest
        lines = (tmp_path / "two.csv").read_text().splitlines()
        (tmp_path / "part.csv").write_text("\n".join(lines[:4]) + "\n")  # the header and 3 rows
        from nlmpc_mj.robustness.runner import completed_indices

        done = completed_indices(tmp_path / "part.csv")
        assert len(done) == 3
        resumed = run(sweep, pool, tmp_path / "part.csv", [t for t in trials(sweep) if t.index not in done])
    assert comparable(resumed) == comparable(two)


def test_noise_changes_the_run_and_the_seed_reproduces_it(sweep, tmp_path):
    rows = {r["index"]: r for r in run(sweep, Inline(), tmp_path / "r.csv")}
    assert rows[0]["integrated_error"] != rows[1]["integrated_error"]  # noise 0 vs 0.02 m


OLD_METRIC_COLUMNS = [
    *("status", "passed", "failure_reason", "error", "integrated_error", "integrated_position_error"),
    *("final_position_error", "final_heading_error", "settling_time", "solver_failures", "steps", "max_abs_u"),
    *("max_abs_w", "input_bound_violations", "wheel_slip_max", "wheel_slip_mean", "max_roll", "max_pitch", "tipped"),
    *("tracking_rms_u", "tracking_rms_w", "computation_overruns", "real_time_factor", "wall_time", "physics_time"),
    *("solver_time", "other_time", "solver_warnings", "physics_warnings"),
]
"""results.csv's metric columns before the warnings' JSON columns and inputs_clipped, written out."""


def test_the_columns_are_the_old_ones_renamed_then_the_added_ones():
    renamed = [runner.RENAMED_COLUMNS.get(c, c) for c in OLD_METRIC_COLUMNS]
    assert [*renamed, *runner.ADDED_COLUMNS] == runner.METRIC_COLUMNS
    # one name, one meaning: metrics.json's physics_warnings is MuJoCo's counters (a dict), never a csv total
    assert "physics_warnings" not in runner.METRIC_COLUMNS and "solver_warnings" not in runner.METRIC_COLUMNS


def test_a_row_keeps_the_runs_warnings_as_totals_and_as_the_same_counts():
    metrics = {
        "status": "completed",
        "failure_reason": None,
        "max_abs_input": [1.5, 2.5],
        "warnings": {"solver": {"Infeasible_Problem_Detected": 2}, "physics": {"mjWARN_BADQACC": 3, "Linesearch": 4}},
    }
    row = runner._flatten(metrics)
    assert row["solver_warning_total"] == 2 and row["physics_warning_total"] == 7
    assert json.loads(row["physics_warning_counts"]) == metrics["warnings"]["physics"]
    assert json.loads(row["solver_warning_counts"]) == metrics["warnings"]["solver"]
    assert (row["max_abs_u"], row["max_abs_w"]) == (1.5, 2.5) and row["tipped"] is False  # kinematic: no tipping
    assert row["wheel_slip_max"] is None and row["inputs_clipped"] is None


def test_resume_reads_and_extends_a_results_csv_without_the_added_columns(sweep, tmp_path):
    """A file an older version wrote (its rows' metrics up to the warnings' totals, under their old names):
    resumed, it is rewritten with the new names and columns (empty in its rows) and the new rows; it reads as a
    fresh run's file, the new columns aside."""
    fresh = run(sweep, Inline(), tmp_path / "fresh.csv")
    old = tmp_path / "old.csv"
    old_name = {new: name for name, new in runner.RENAMED_COLUMNS.items()}
    with (tmp_path / "fresh.csv").open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = [old_name.get(c, c) for c in reader.fieldnames if c not in runner.NEWER_COLUMNS]
        kept = [{old_name.get(k, k): v for k, v in row.items()} for row in reader if int(row["index"]) < 5]
    with old.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=header, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(kept)
    assert runner.completed_indices(old) == set(range(5))
    rows = run(sweep, Inline(), old, [t for t in trials(sweep) if t.index >= 5])
    assert (old.read_text().splitlines()[0]).split(",") == list(
        csv.DictReader((tmp_path / "fresh.csv").open()).fieldnames
    )
    added = set(runner.NEWER_COLUMNS)
    assert [r["inputs_clipped"] for r in rows] == [""] * 5 + [0] * 3
    assert [{k: v for k, v in r.items() if k not in added} for r in comparable(rows)] == [
        {k: v for k, v in r.items() if k not in added} for r in comparable(fresh)
    ]


def test_a_broken_trial_is_a_row_with_its_reason():
    """A trial whose config the parent could not make (a value that makes it invalid) is an error row, not the
    end of the sweep."""
    from nlmpc_mj.errors import ConfigError

    bad = ConfigError("sweep.toml", "plant.mismatch.chassis_mass_scale", "must be > 0, got -1.0")
    row = run_trial(
        "base.toml", bad, {"index": 0, "controller": "x", "level": "l", "seed": 1, "params": {}}, 0.05, None
    )
    assert row["status"] == "error" and row["passed"] is False
    assert row["error"] == "ConfigError: sweep.toml: plant.mismatch.chassis_mass_scale: must be > 0, got -1.0"


def test_dask_cluster_gives_the_same_results(sweep, dask_cluster, tmp_path):
    local = run(sweep, Inline(), tmp_path / "local.csv")
    with executor(1, dask_cluster.scheduler_address) as pool:
        remote = run(sweep, pool, tmp_path / "dask.csv")
    assert comparable(remote) == comparable(local)


def run_trial_tasks(cluster) -> int:
    """run_trial tasks whose results the cluster's scheduler received (it runs in this process)."""
    prefix = cluster.scheduler.task_prefixes.get("run_trial")
    return 0 if prefix is None else prefix.state_counts["memory"]


def test_cli_sweep_on_a_dask_cluster_writes_what_a_local_run_gives(sweep, dask_cluster, tmp_path):
    """`nlmpc-mj sweep --cluster ADDRESS`: all 8 trials run on the cluster's workers; results.csv, summary.md
    and the figure are those of the same sweep run in this process."""
    import subprocess
    import sys

    from nlmpc_mj.robustness.report import figures, summary_markdown

    local = run(sweep, Inline(), tmp_path / "local.csv")
    before = run_trial_tasks(dask_cluster)
    out = tmp_path / "out"
    path = tmp_path / "small.toml"  # written by the sweep fixture
    cmd = [sys.executable, "-m", "nlmpc_mj.cli", "sweep", str(path), "--out", str(out), "--rrd", "none"]
    proc = subprocess.run(
        [*cmd, "--cluster", dask_cluster.scheduler_address], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert run_trial_tasks(dask_cluster) - before == 8
    remote = sorted(read_results(out / "results.csv"), key=lambda r: r["index"])
    assert comparable(remote) == comparable(local)
    passed = sum(r["passed"] is True for r in local)
    assert f"small: {passed} of 8 trials passed" in proc.stdout
    summary = (out / "summary.md").read_text()
    assert summary == summary_markdown(sweep, read_results(out / "results.csv"), f"nlmpc-mj sweep {path}")
    assert summary == summary_markdown(sweep, local, f"nlmpc-mj sweep {path}")  # the local run's, paired table too
    expected = figures(sweep, local)
    assert set(expected) == {"sensor_noise_std.png"}
    assert {p.name for p in out.glob("*.png")} == set(expected)


def test_unreachable_cluster_fails_clearly_and_quickly():
    start = time.monotonic()
    with (
        pytest.raises(OutputError, match=r"cannot reach the Dask cluster at tcp://127\.0\.0\.1:9 "),
        executor(1, "tcp://127.0.0.1:9", timeout=2.0),
    ):
        pass
    assert time.monotonic() - start < 15.0


def test_results_csv_header_has_the_swept_keys(sweep, tmp_path):
    run(sweep, Inline(), tmp_path / "h.csv")
    header = next(csv.reader((tmp_path / "h.csv").open()))
    assert header[:7] == [
        "index",
        "controller",
        "level",
        "replicate",
        "seed",
        "plant.mismatch.sensor_noise_std",
        "plant.mismatch.measurement_delay",
    ]


def test_rrd_failed_keeps_exactly_the_failed_trials_recordings(sweep, tmp_path):
    run_sweep(sweep, trials(sweep), Inline(), tmp_path / "r.csv", "failed")
    rows = read_results(tmp_path / "r.csv")
    kept = {p.name for p in (tmp_path / "rrd").iterdir()}
    failed = {f"small-{r['index']:05d}-{r['controller']}.rrd" for r in rows if r["passed"] is not True}
    assert kept == failed and 0 < len(failed) < len(rows)


@pytest.mark.slow
def test_cli_sweep_writes_results_and_summary_and_refuses_to_overwrite(tmp_path):
    import subprocess

    path = tmp_path / "small.toml"
    path.write_text(SWEEP)
    cmd = sweep_command(path, tmp_path / "out")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert len(read_results(tmp_path / "out" / "results.csv")) == 8
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| exp | sensor_noise_std=[0, 0, 0] | 1 |" in summary and "| const | montecarlo | 2 |" in summary
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "use --resume" in again.stderr
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0 and len(read_results(tmp_path / "out" / "results.csv")) == 8


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_sweep_keeping_finished_rows_and_resume_finishes_it(tmp_path, sig):
    import signal
    import subprocess

    path = tmp_path / "long.toml"
    path.write_text(SWEEP.replace("trials = 2", "trials = 400"))
    cmd = sweep_command(path, tmp_path / "out")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    results = tmp_path / "out" / "results.csv"
    deadline = time.monotonic() + 120
    while (not results.exists() or len(results.read_text().splitlines()) < 20) and time.monotonic() < deadline:
        time.sleep(0.2)
    # like Ctrl-C in a terminal, SIGINT goes to the whole process group (the workers ignore it)
    if sig == "SIGINT":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    rows = read_results(results)
    assert 0 < len(rows) < 804 and {r["status"] for r in rows} <= {"completed", "failed"}
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    final = read_results(results)
    assert sorted(r["index"] for r in final) == list(range(804))


def test_a_sweeps_requirements_are_columns_and_passing_is_satisfying_them_all(tmp_path):
    """Robustness columns equal an independent computation from the same rows' metrics, and passed follows."""
    from sweeps import SWEEP as BASE

    path = tmp_path / "req.toml"
    path.write_text(
        BASE + '[requirements]\nnear = "always[1.8,2](position_error < 0.25)"\n[pass]\nfinal_position_error = 0.19\n'
    )
    rows = run(load_sweep(path), Inline(), tmp_path / "r.csv")
    header = (tmp_path / "r.csv").read_text().splitlines()[0].split(",")
    assert header[-2:] == ["robustness.pass", "robustness.near"]
    for r in rows:
        assert r["robustness.pass"] == pytest.approx(0.19 - r["final_position_error"], abs=1e-12)
        # the last sample of [1.8, 2] is the end: the rule's error is at most the window's worst
        assert r["robustness.near"] <= 0.25 - r["final_position_error"] + 1e-12
        assert r["passed"] is (r["robustness.pass"] >= 0 and r["robustness.near"] >= 0)
    assert {r["passed"] for r in rows} == {True, False}  # both outcomes occur in this small sweep
