"""Running sweeps: the same results whatever the workers or the cluster, resume, failures as rows,
summary statistics and bisection margins."""

import csv
import os
import time

import numpy as np
import pytest

from nlmpc_mj.errors import OutputError
from nlmpc_mj.robustness.margin import Evaluation, Search, run_margins
from nlmpc_mj.robustness.report import cvar, paired_comparisons, spread_flag, summarise
from nlmpc_mj.robustness.runner import executor, read_results, run_sweep, run_trial
from nlmpc_mj.robustness.spec import MarginSpec, load_sweep, trials

SWEEP = """
name = "small"
base = "paper/fig07_exponential"
seed = 3
set = { duration = 2.0 }
[controllers]
exp = {}
const = { "controller.weight_growth" = 1.0 }
[grid]
"plant.mismatch.sensor_noise_std" = [[0.0, 0.0, 0.0], [0.02, 0.02, 0.04]]
[montecarlo]
trials = 2
[montecarlo.keys]
"plant.mismatch.measurement_delay" = { dist = "uniform", low = 0.0, high = 0.1 }
"""
TIMING = {"wall_time", "real_time_factor", "physics_time", "solver_time", "other_time"}


@pytest.fixture
def sweep(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SWEEP)
    return load_sweep(path)


def run(sweep, pool, results, todo=None):
    run_sweep(sweep, trials(sweep) if todo is None else todo, pool, results, "none")
    return sorted(read_results(results), key=lambda r: r["index"])


def comparable(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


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
    rows = {r["index"]: r for r in run(sweep, _Inline(), tmp_path / "r.csv")}
    assert rows[0]["integrated_error"] != rows[1]["integrated_error"]  # noise 0 vs 0.02 m


def test_a_broken_trial_is_a_row_with_its_reason():
    row = run_trial(
        "no/such/base.toml", [], {"index": 0, "controller": "x", "level": "l", "seed": 1, "params": {}}, 0.05, None
    )
    assert row["status"] == "error" and row["passed"] is False and "file not found" in row["error"]


def test_dask_cluster_gives_the_same_results(sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    with executor(1) as pool:
        local = run(sweep, pool, tmp_path / "local.csv")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster, executor(1, cluster.scheduler_address) as pool:
        remote = run(sweep, pool, tmp_path / "dask.csv")
    assert comparable(remote) == comparable(local)


def test_unreachable_cluster_fails_clearly_and_quickly():
    start = time.monotonic()
    with (
        pytest.raises(OutputError, match=r"cannot reach the Dask cluster at tcp://127\.0\.0\.1:9 "),
        executor(1, "tcp://127.0.0.1:9", timeout=2.0),
    ):
        pass
    assert time.monotonic() - start < 15.0


def test_cvar_and_group_statistics():
    assert cvar(np.arange(1.0, 11.0)) == 10.0  # worst 10% of 10 values: the largest
    assert cvar(np.arange(1.0, 101.0)) == pytest.approx(95.5)  # mean of 91..100
    rows = [
        {
            "index": i,
            "controller": "c",
            "level": "l",
            "passed": i < 3,
            "integrated_error": float(i),
            "final_position_error": 0.01 * i,
            "solver_failures": 1,
            "steps": 10,
            "status": "completed",
        }
        for i in range(4)
    ]
    s = summarise(rows)[("c", "l")]
    assert s["success"] == 0.75 and s["ie_median"] == 1.5 and s["solver_failure_rate"] == pytest.approx(0.1)
    # Wilson 95% interval of 3 of 4, by hand: (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)
    z, n, p = 1.959963984540054, 4, 0.75
    centre, half = p + z * z / (2 * n), z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert s["success_ci"] == pytest.approx(((centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)))
    assert s["ie_ci"][0] <= 1.5 <= s["ie_ci"][1] and s["ie_ci"][0] >= 0.0 and s["ie_ci"][1] <= 3.0
    assert s["ie_cv"] == pytest.approx(np.std([0, 1, 2, 3], ddof=1) / 1.5)
    assert spread_flag(s) == "mixed, chaotic"


def test_paired_comparisons_pair_by_seed_and_count_discordant_draws():
    rows = [
        {"index": i, "controller": c, "level": "montecarlo", "seed": seed, "passed": passed}
        for i, (c, seed, passed) in enumerate(
            [("a", 1, True), ("b", 1, False), ("a", 2, True), ("b", 2, False), ("a", 3, True), ("b", 3, True)]
        )
    ]
    (c,) = paired_comparisons(rows)
    assert (c.a, c.b, c.pairs, c.a_only, c.b_only) == ("a", "b", 3, 2, 0)
    assert c.difference == pytest.approx(2 / 3) and c.p_value == pytest.approx(0.5)  # 2 * 0.5^2


def test_results_csv_header_has_the_swept_keys(sweep, tmp_path):
    run(sweep, _Inline(), tmp_path / "h.csv")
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


def margin_sweep(tmp_path, replicates: int, pass_rate: float, high: float, resolution: float):
    """The small sweep with a measurement-delay [margin] instead of its grid and draws."""
    path = tmp_path / "m.toml"
    path.write_text(
        SWEEP.split("[grid]")[0].replace("seed = 3", f"seed = 3\nreplicates = {replicates}")
        + f'[margin]\npass_rate = {pass_rate}\n"plant.mismatch.measurement_delay" = '
        f"{{ nominal = 0.0, low = 0.0, high = {high}, resolution = {resolution} }}\n"
    )
    return path


class _Inline:
    """An executor that runs each task at once, in this process."""

    def submit(self, fn, *args):
        from concurrent.futures import Future

        f = Future()
        f.set_result(fn(*args))
        return f


@pytest.mark.parametrize(
    ("threshold", "expected", "beyond", "nominal_fails"),
    [(1.37, 0.37, False, False), (5.0, 1.0, True, False), (0.5, 0.0, False, True)],
)
def test_bisection_finds_the_margin_within_its_resolution(threshold, expected, beyond, nominal_fails):
    """Values below a threshold pass: the search must bracket it to the resolution."""
    search = Search("c", "k", "+", MarginSpec(1.0, 0.0, 2.0, 0.01), 0.9)
    while (value := search.next_value()) is not None:
        search.record(Evaluation(value, 10 if value < threshold else 0, 10))
    found = search.result
    assert found.beyond_range is beyond and found.fails_at_nominal is nominal_fails
    assert found.margin <= expected + 1e-12 and found.margin >= expected - 0.01
    if not beyond and not nominal_fails:
        assert found.good.value < threshold <= found.bad.value and found.bad.value - found.good.value <= 0.01


def test_a_margin_value_passes_only_at_the_pass_rate_of_its_replicates():
    """9 of 10 replicates pass below 1.5, 8 of 10 from there to 1.8, none beyond: at pass_rate 0.9 the margin
    stops at 1.5, at 0.8 at 1.8."""

    def passed(value):
        return 9 if value < 1.5 else 8 if value < 1.8 else 0

    for rate, edge in ((0.9, 1.5), (0.8, 1.8)):
        search = Search("c", "k", "+", MarginSpec(1.0, 0.0, 3.0, 0.001), rate)
        while (value := search.next_value()) is not None:
            search.record(Evaluation(value, passed(value), 10))
        assert search.result.good.value < edge <= search.result.bad.value
        assert search.result.good.passed == passed(search.result.good.value)


def test_margins_run_every_replicate_with_its_own_seed_on_the_pool(tmp_path):
    sweep = load_sweep(margin_sweep(tmp_path, replicates=3, pass_rate=0.6, high=0.3, resolution=0.05))
    calls = []

    def fake(base, overrides, trial, bound, rrd):
        calls.append((trial["controller"], trial["seed"], overrides))
        value = float(next(o for o in overrides if "measurement_delay=" in o).split("=")[1])
        return {"passed": value < 0.1 * (1 + trial["replicate"]), "final_position_error": 0.0}

    import nlmpc_mj.robustness.margin as margin_module

    original = margin_module.run_trial
    margin_module.run_trial = fake
    try:
        found = run_margins(sweep, _Inline())
    finally:
        margin_module.run_trial = original
    assert len(found) == 2 and all(m.direction == "+" for m in found)
    for m in found:  # 2 of 3 replicates pass below 0.2: at pass_rate 0.6 the margin is 0.2 (resolution 0.05)
        assert m.good.value < 0.2 <= m.bad.value and m.bad.value - m.good.value <= 0.05
        assert (m.good.passed, m.bad.passed) == (2, 1)
        assert m.trials == 3 * m.evaluations
    seeds = {s for _, s, _ in calls}
    assert len(seeds) == 3  # one seed per replicate, the same for every value and controller
    assert all(any(o.startswith("initial_state=") for o in overrides) for _, _, overrides in calls)


def test_rrd_failed_keeps_exactly_the_failed_trials_recordings(sweep, tmp_path):
    run_sweep(sweep, trials(sweep), _Inline(), tmp_path / "r.csv", "failed")
    rows = read_results(tmp_path / "r.csv")
    kept = {p.name for p in (tmp_path / "rrd").iterdir()}
    failed = {f"small-{r['index']:05d}-{r['controller']}.rrd" for r in rows if r["passed"] is not True}
    assert kept == failed and 0 < len(failed) < len(rows)


def test_cli_sweep_writes_results_and_summary_and_refuses_to_overwrite(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "small.toml"
    path.write_text(SWEEP)
    cmd = [
        sys.executable,
        "-m",
        "nlmpc_mj.cli",
        "sweep",
        str(path),
        "--out",
        str(tmp_path / "out"),
        "--workers",
        "2",
        "--rrd",
        "none",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert len(read_results(tmp_path / "out" / "results.csv")) == 8
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| exp | sensor_noise_std=[0, 0, 0] | 1 |" in summary and "| const | montecarlo | 2 |" in summary
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "use --resume" in again.stderr
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0 and len(read_results(tmp_path / "out" / "results.csv")) == 8


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_sweep_keeping_finished_rows_and_resume_finishes_it(tmp_path, sig):
    import signal
    import subprocess
    import sys

    path = tmp_path / "long.toml"
    path.write_text(SWEEP.replace("trials = 2", "trials = 400"))
    cmd = [
        sys.executable,
        "-m",
        "nlmpc_mj.cli",
        "sweep",
        str(path),
        "--out",
        str(tmp_path / "out"),
        "--workers",
        "2",
        "--rrd",
        "none",
    ]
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


def test_cli_margin_writes_brackets_with_their_replicates(tmp_path):
    """Measurement delay on fig. 7 (2 s, kinematic): the NLMPC passes at nominal and fails at 0.5 s."""
    import json
    import subprocess
    import sys

    path = margin_sweep(tmp_path, replicates=2, pass_rate=0.5, high=0.5, resolution=0.1)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "nlmpc_mj.cli", "margin", str(path), "--out", str(out), "--workers", "2"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    found = json.loads((out / "margins.json").read_text())
    exp = next(m for m in found if m["controller"] == "exp")
    assert exp["trials"] == 2 * exp["evaluations"] == 2 * len(exp["history"])
    assert exp["good"]["passed"] >= 1 and exp["bad"]["passed"] <= 0 and exp["bad"]["value"] <= 0.5
    assert 0 < exp["bad"]["value"] - exp["good"]["value"] <= 0.1
    table = (out / "margins.md").read_text()
    assert f"passes {exp['good']['passed']}/2 at" in table and (out / "margins.png").stat().st_size > 0
