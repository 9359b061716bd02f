"""Sweeps and margins under faults: a worker process killed (by its own trial, or from the test, as the
out-of-memory killer or a segfault would) costs at most its own trial; a trial that kills its worker again
when rerun alone is one ``crashed`` row; --resume supersedes a trial's earlier rows; the exit status says
whether some trial has no result. On the local process pool and on a Dask cluster."""

import csv
import io
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import faults
import pytest
from sweeps import SWEEP, Inline, comparable, margin_sweep, run

import nlmpc_mj.robustness.margin as margin_module
import nlmpc_mj.robustness.runner as runner
from nlmpc_mj.errors import OutputError
from nlmpc_mj.robustness.margin import margins_markdown, run_margins
from nlmpc_mj.robustness.report import summary_markdown
from nlmpc_mj.robustness.runner import (
    EXIT_INCOMPLETE,
    compact_results,
    completed_indices,
    executor,
    exit_message,
    exit_status,
    read_results,
    run_sweep,
)
from nlmpc_mj.robustness.spec import load_sweep, trials

HERE = Path(__file__).parent
CRASHED = "worker killed by SIGKILL when rerun alone"


@pytest.fixture
def clean(sweep, tmp_path):
    """The small sweep's rows (by index), run in this process without faults."""
    return run(sweep, Inline(), tmp_path / "clean.csv")


def plan_for(tmp_path, **kinds):
    """A plan of :mod:`faults`: which trials kill their worker, always, once, or hang to be killed."""
    return {"marks": str(tmp_path / "marks"), **kinds}


def data_lines(path: Path) -> int:
    """Rows in a CSV file (not counting the header)."""
    with path.open(newline="") as handle:
        return sum(1 for _ in csv.reader(handle)) - 1


def differences(rows, clean, skip=frozenset()):
    """The rows that differ from the clean run's (wall-time columns aside), as {index: {column: (got, clean)}}."""
    got, want = comparable(rows), comparable(clean)
    out = {}
    for i in range(len(clean)):
        if i not in skip and got[i] != want[i]:
            out[i] = {k: (got[i].get(k), want[i].get(k)) for k in got[i].keys() | want[i].keys()}
            out[i] = {k: v for k, v in out[i].items() if v[0] != v[1]}
    return out


def same_except(rows, clean, skip):
    """Rows equal to the clean run's (wall-time columns aside), except at the indices ``skip``."""
    keep = [i for i in range(len(clean)) if i not in skip]
    assert [r["index"] for r in rows] == [r["index"] for r in clean]
    return [comparable(rows)[i] for i in keep] == [comparable(clean)[i] for i in keep]


def kill_when_started(plan, index):
    """A thread that SIGKILLs the worker running hung trial ``index`` as soon as it starts."""
    thread = threading.Thread(target=lambda: os.kill(faults.wait_for_pid(plan, index), signal.SIGKILL), daemon=True)
    thread.start()
    return thread


# --- the local process pool ------------------------------------------------------------------------------


def test_a_trial_that_kills_its_worker_is_rerun_once_alone_then_crashed_and_the_others_are_unaffected(
    sweep, clean, tmp_path, monkeypatch
):
    """Trial 2 SIGKILLs its worker every time, trial 5 the first time only, on 2 workers."""
    plan = plan_for(tmp_path, always=[2], once=[5])
    monkeypatch.setattr(runner, "run_trial", faults.killing(plan))
    results = tmp_path / "r.csv"
    with executor(2) as pool:
        rows = run(sweep, pool, results)
    assert data_lines(results) == len(rows) == 8  # one row per trial, nothing lost
    crashed = rows[2]
    assert crashed["status"] == "crashed" and crashed["passed"] is False and crashed["error"] == CRASHED
    for key in ("controller", "level", "replicate", "seed", "plant.mismatch.sensor_noise_std"):
        assert crashed[key] == clean[2][key]
    assert faults.runs(plan, 2) == 2  # with the others, then once alone: no more
    assert faults.runs(plan, 5) == 2 and rows[5]["status"] == "completed"  # died once, passed on its retry
    assert same_except(rows, clean, {2})  # bit-identical rows for every other trial, trial 5 included
    assert exit_status(rows) == EXIT_INCOMPLETE == 3
    assert exit_message(rows) == (
        f"1 of 8 trials have no result: 1 crashed (first: trial 2: {CRASHED}); rerun them with --resume"
    )


@pytest.mark.parametrize(
    ("fn", "args", "outcome"),
    [
        (signal.raise_signal, (signal.SIGKILL,), runner.Crash(CRASHED)),
        (signal.raise_signal, (signal.SIGSEGV,), runner.Crash("worker killed by SIGSEGV when rerun alone")),
        (os._exit, (3,), runner.Crash("worker exited with status 3 when rerun alone")),
        (faults.row, (4,), faults.row(4)),
        (int, ("x",), runner.Failure("worker failed: ValueError: invalid literal for int() with base 10: 'x'")),
    ],
    ids=["sigkill", "sigsegv", "exit-3", "result", "raised"],
)
def test_a_task_run_alone_gives_its_result_or_how_its_worker_died(fn, args, outcome):
    """run_alone's worker is a process of its own: its exit code says how it died (-N for signal N)."""
    with executor(1) as pool:
        assert pool.run_alone(fn, *args) == outcome


def test_a_trial_that_raised_is_not_advised_resume_but_a_crash_is():
    """A trial whose controller raised or returned a bad output raises again on a rerun; a crash may not."""
    rows = [
        {"index": 0, "status": "completed", "error": ""},
        {"index": 1, "status": "error", "error": "Bad.compute at sample 20 (t = 1 s): the input is not finite"},
        {"index": 2, "status": "error", "error": "RuntimeError: the plug-in broke at t = 1 s"},
    ]
    assert exit_status(rows) == 3
    assert exit_message(rows) == (
        "2 of 3 trials have no result: 2 raised (first: trial 1: Bad.compute at sample 20 (t = 1 s): the input is "
        "not finite); a rerun raises the same: fix the cause (their error column), then --resume reruns them"
    )
    lost = {"index": 3, "status": "error", "error": "worker failed: BrokenProcessPool: a worker process died"}
    crashed = {"index": 4, "status": "crashed", "error": CRASHED}
    assert exit_message([rows[0], lost, crashed]) == (
        f"2 of 3 trials have no result: 1 crashed (first: trial 4: {CRASHED}); 1 lost to the executor (first: "
        "trial 3: worker failed: BrokenProcessPool: a worker process died); rerun them with --resume"
    )
    assert exit_message([*rows, crashed]).endswith(
        "; rerun the others with --resume; those that raised raise the same on a rerun: fix the cause first"
    )


def test_local_workers_import_mujoco_without_glfws_probe_process(monkeypatch):
    """``import mujoco`` imports glfw (MUJOCO_GL unset), which probes its library in a child Python; a worker
    killed during that import left the probe to print a BrokenPipeError traceback on the sweep's stderr. The
    local workers run with MUJOCO_GL=disable: their import imports no glfw and starts no process."""
    import probes

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH")) if p)}
    code = "import probes; print(repr(probes.mujoco_import()))"
    outside = eval(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env).stdout)
    with executor(1) as pool:  # its workers import MuJoCo as they start (the runner imports the config loader)
        _, glfw, started = pool.submit(probes.mujoco_import).result()
    assert not glfw and started == []
    assert "MUJOCO_GL" not in os.environ  # the user's environment is restored once the pool is closed
    if not outside[2]:
        pytest.skip("this installation's `import mujoco` starts no probe process anyway")
    assert outside[0] and any("glfwGetVersion" in " ".join(map(str, args)) for args in outside[2])


def test_a_worker_killed_from_outside_costs_no_trial(sweep, clean, tmp_path, monkeypatch):
    """The test SIGKILLs the worker running trial 3: it and the trial sharing the pool rerun, nothing is lost."""
    plan = plan_for(tmp_path, hang=[3])
    monkeypatch.setattr(runner, "run_trial", faults.killing(plan))
    results = tmp_path / "r.csv"
    with executor(2) as pool:
        killer = kill_when_started(plan, 3)
        rows = run(sweep, pool, results)
    killer.join(5)
    assert faults.runs(plan, 3) == 2
    assert data_lines(results) == 8 and same_except(rows, clean, set())
    assert exit_status(rows) == 0 and exit_message(rows) == ""


def test_resume_reruns_a_crashed_trial_and_its_new_row_supersedes_the_old(sweep, clean, tmp_path, monkeypatch):
    results = tmp_path / "r.csv"
    plan = plan_for(tmp_path, always=[2])
    with executor(2) as pool:
        with monkeypatch.context() as patch:
            patch.setattr(runner, "run_trial", faults.killing(plan))
            first = run(sweep, pool, results)
        assert first[2]["status"] == "crashed"
        done = completed_indices(results)
        assert done == set(range(8)) - {2}  # a crashed trial is still to do
        resumed = run(sweep, pool, results, [t for t in trials(sweep) if t.index not in done])
    assert data_lines(results) == 8 and same_except(resumed, clean, set())
    assert exit_status(resumed) == 0


def test_a_stop_request_still_ends_a_pool_sweep_after_the_trial_in_hand(sweep, tmp_path):
    results = tmp_path / "r.csv"
    seen = []
    with executor(2) as pool, pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, trials(sweep), pool, results, "none", seen.append, lambda: len(seen) >= 3)
    rows = read_results(results)
    assert len(rows) == 3 and {r["status"] for r in rows} <= {"completed", "failed"}


def test_a_process_pool_of_the_callers_own_is_not_retried_but_every_trial_has_its_row(sweep, tmp_path, monkeypatch):
    """run_sweep cannot replace a ProcessPoolExecutor it did not make: the trials it broke are error rows
    (rerun by --resume, exit status 3), not an exception."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    monkeypatch.setattr(runner, "run_trial", faults.killing(plan_for(tmp_path, always=[2])))
    results = tmp_path / "r.csv"
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        rows = run(sweep, pool, results)
    assert data_lines(results) == 8 and rows[2]["status"] == "error"
    assert all(r["error"].startswith("worker failed: BrokenProcessPool") for r in rows if r["status"] == "error")
    assert exit_status(rows) == 3 and completed_indices(results) == {r["index"] for r in rows if r["error"] == ""}


def test_a_margin_replicate_that_kills_its_worker_counts_as_failing_and_is_reported(tmp_path, monkeypatch):
    """Replicate 0 of the first search's nominal value (trial 1) kills its worker every time."""
    sweep = load_sweep(margin_sweep(tmp_path, replicates=2, pass_rate=0.5, high=0.5, resolution=0.25))
    plan = plan_for(tmp_path, always=[1])
    monkeypatch.setattr(margin_module, "run_trial", faults.killing(plan))
    with executor(2) as pool:
        found = run_margins(sweep, pool)
    assert len(found) == 2 and faults.runs(plan, 1) == 2
    nominal = found[0].history[0]
    assert (nominal.value, nominal.trials, nominal.lost, nominal.lost_reason) == (0.0, 2, 1, CRASHED)
    assert nominal.passed <= 1  # the crashed replicate did not pass
    assert found[0].lost == 1 and found[1].lost == 0
    assert margin_module.exit_status(found) == 3
    total = sum(m.trials for m in found)
    message = f"1 of {total} margin replicates have no result (counted as failing); first at 0: {CRASHED}"
    assert margin_module.exit_message(found) == message
    assert "1 replicates had no result (their worker process died twice, or the trial raised) and count as " in (
        margins_markdown(sweep, found, "cmd")
    )


# --- results.csv written by earlier runs ------------------------------------------------------------------


def test_an_old_resumed_sweeps_rows_count_once_and_are_compacted(sweep, clean, tmp_path):
    """The issue's results.csv: the first run's rows 'worker failed: BrokenProcessPool', then --resume's reruns
    of the same trials appended after them. The later row of a trial supersedes the earlier."""
    good = tmp_path / "clean.csv"  # written by the clean fixture
    header, *lines = good.read_bytes().decode().splitlines(keepends=True)
    columns = next(csv.reader([header]))
    in_file = list(csv.DictReader(io.StringIO("".join([header, *lines]))))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore")
    for r in in_file[3:]:
        cells = {k: r[k] for k in ("index", "controller", "level", "replicate", "seed")}
        writer.writerow(cells | {"status": "error", "passed": False, "error": "worker failed: BrokenProcessPool: ..."})
    broken = text.getvalue().splitlines(keepends=True)
    results = tmp_path / "results.csv"
    results.write_text(header + "".join(lines[:3] + broken), newline="")
    assert completed_indices(results) == {int(r["index"]) for r in in_file[:3]}  # the error rows are to do
    results.write_text(header + "".join(lines[:3] + broken + lines[3:]), newline="")
    assert data_lines(results) == 13
    rows = sorted(read_results(results), key=lambda r: r["index"])
    assert comparable(rows) == comparable(clean) and completed_indices(results) == set(range(8))
    command = "nlmpc-mj sweep small.toml"
    assert summary_markdown(sweep, rows, command) == summary_markdown(sweep, clean, command)
    assert f"`{command}`: 8 trials" in summary_markdown(sweep, rows, command)
    compact_results(results)
    assert results.read_bytes() == good.read_bytes()


def test_a_crash_during_the_rewrite_leaves_results_csv_as_it_was(sweep, tmp_path, monkeypatch):
    results = tmp_path / "r.csv"
    run(sweep, Inline(), results)
    first = results.read_bytes().decode().splitlines(keepends=True)[1]
    with results.open("a", newline="") as handle:  # a rerun of trial 0 appended
        handle.write(first)
    before = results.read_bytes()

    def full_disk(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OSError, match="No space left"):
        compact_results(results)
    assert results.read_bytes() == before and [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    assert len(read_results(results)) == 8  # read as one row per trial all the same
    # run_sweep's own compaction at its end fails the same way without losing the rows
    run_sweep(sweep, [], Inline(), results, "none")
    assert results.read_bytes() == before


def test_a_row_cut_short_by_a_kill_is_dropped_and_its_trial_rerun(sweep, clean, tmp_path):
    """A sweep killed while writing a row leaves half a line: it is not a result, and the resumed sweep's rows
    do not run into it."""
    results = tmp_path / "r.csv"
    run(sweep, Inline(), results)
    *kept, last = results.read_bytes().decode().splitlines(keepends=True)
    cut = int(next(csv.reader([last]))[0])
    results.write_bytes(("".join(kept) + last[: len(last) // 2]).encode())  # no line end
    done = completed_indices(results)
    assert done == set(range(8)) - {cut} and len(read_results(results)) == 7
    resumed = run(sweep, Inline(), results, [t for t in trials(sweep) if t.index not in done])
    assert data_lines(results) == 8 and comparable(resumed) == comparable(clean)


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not a results.csv (not text"),
        (b"a,b,c\r\n1,2,3\r\n", "not a sweep's results.csv (no index, controller, status column)"),
    ],
)
def test_resume_refuses_a_file_that_is_not_a_results_csv(sweep, tmp_path, content, problem):
    results = tmp_path / "r.csv"
    results.write_bytes(content)
    for call in (completed_indices, read_results, lambda r: run_sweep(sweep, trials(sweep), Inline(), r, "none")):
        with pytest.raises(OutputError, match=re.escape(problem)):
            call(results)
    assert results.read_bytes() == content


def test_resume_refuses_the_results_csv_of_another_sweep(sweep, tmp_path):
    """Its columns differ (here: no Monte Carlo key): appending would put values under the wrong columns."""
    path = tmp_path / "grid.toml"
    path.write_text(SWEEP.split("[montecarlo]")[0])
    results = tmp_path / "r.csv"
    run(load_sweep(path), Inline(), results)
    before = results.read_bytes()
    with pytest.raises(OutputError, match="written by a different sweep"):
        run_sweep(sweep, trials(sweep), Inline(), results, "none")
    assert results.read_bytes() == before


def test_cli_sweep_resume_on_a_file_that_is_not_a_results_csv_is_bad_input(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_bytes(b"\x00\xff\xfe binary")
    proc = cli(["sweep", str(path), "--out", str(out), "--workers", "1", "--rrd", "none", "--resume"])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith(f"error: {out / 'results.csv'}: not a results.csv (not text")


# --- Dask --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fragile_cluster():
    """A local Dask cluster of 2 single-threaded worker processes whose scheduler gives up on a task after it
    killed 2 workers (allowed-failures 1: one retry, as the local pool). The sweep keeps one task per worker
    thread in flight (runner.DaskPool), so that only the running task is blamed for a worker's death
    (worker-saturation 1.0 alone queues only a large task group's tasks: a sweep's first ones were assigned
    several to a worker)."""
    distributed = pytest.importorskip("distributed")
    import dask

    config = {"distributed.scheduler.allowed-failures": 1, "distributed.scheduler.worker-saturation": 1.0}
    with dask.config.set(config):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    with cluster:
        yield cluster


def wait_for_workers(cluster, n=2):
    """Until the nannies have restarted the workers killed by an earlier test."""
    from distributed import Client

    with Client(cluster.scheduler_address, timeout="10s") as client:
        client.wait_for_workers(n, timeout=60)


def test_dask_a_trial_that_kills_its_workers_is_crashed_and_the_others_are_rerun(
    sweep, clean, fragile_cluster, tmp_path, monkeypatch
):
    wait_for_workers(fragile_cluster)
    plan = plan_for(tmp_path, always=[2], once=[5])
    monkeypatch.setattr(runner, "run_trial", faults.killing(plan))
    with executor(1, fragile_cluster.scheduler_address) as pool:
        rows = run(sweep, pool, tmp_path / "r.csv")
    assert len(rows) == 8 and rows[2]["status"] == "crashed" and rows[2]["passed"] is False
    assert rows[2]["error"] == "worker died on every attempt (2 workers): Dask KilledWorker, see the workers' logs"
    # Trial 5 runs at least twice: once to kill its worker, once to its row; a third time if a worker dies
    # (trial 2's) while holding its finished row, which the scheduler then recomputes (seen once in 10 runs).
    assert faults.runs(plan, 2) == 2 and faults.runs(plan, 5) >= 2
    assert same_except(rows, clean, {2})
    assert exit_status(rows) == 3


def test_dask_a_result_whose_worker_dies_while_the_client_fetches_it_is_still_the_result(tmp_path, monkeypatch):
    """The race that made the next test intermittent, made certain: a task finishes, the next task kills its
    worker 0.2 s later, and the client (slowed by 0.6 s, as on a loaded machine) has fetched the result but
    handles the response after the scheduler said the result was lost. Dask's own executor
    (``client.get_executor()``) then failed the finished task with "ValueError: too many values to unpack
    (expected 3)": a trial that ran became an error row. DaskPool waits for the recomputed result."""
    distributed = pytest.importorskip("distributed")
    from concurrent.futures import wait

    gather = distributed.Client._gather_remote

    async def slow_gather(self, direct, local_worker):
        import asyncio

        response = await gather(self, direct, local_worker)
        await asyncio.sleep(0.6)
        return response

    monkeypatch.setattr(distributed.Client, "_gather_remote", slow_gather)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0")
    with cluster, executor(1, cluster.scheduler_address) as pool:
        for index in range(2):
            result = pool.submit(faults.row, index)
            killer = pool.submit(faults.die_once, str(tmp_path / f"died-{index}"), 0.2)
            wait([result, killer], timeout=120)
            assert result.exception() is None and result.result() == faults.row(index)
            assert (tmp_path / f"died-{index}").exists()  # the worker died after the result was computed


def test_dask_a_worker_killed_from_outside_costs_no_trial(sweep, clean, fragile_cluster, tmp_path, monkeypatch):
    wait_for_workers(fragile_cluster)
    plan = plan_for(tmp_path, hang=[3])
    monkeypatch.setattr(runner, "run_trial", faults.killing(plan))
    with executor(1, fragile_cluster.scheduler_address) as pool:
        killer = kill_when_started(plan, 3)
        rows = run(sweep, pool, tmp_path / "r.csv")
    killer.join(5)
    assert [r["index"] for r in rows] == [r["index"] for r in clean]
    assert differences(rows, clean) == {}  # names the rows and columns that differ, if any
    assert faults.runs(plan, 3) == 2 and exit_status(rows) == 0


# --- the command line (the exit status 3 needs cli.py to call exit_status) -----------------------------


def cli(args, plan=None, timeout=300):
    """``nlmpc-mj ARGS`` in a subprocess, its trials planned to kill their workers by :mod:`faults` if ``plan``."""
    code = "import sys; from nlmpc_mj.cli import main; sys.exit(main(sys.argv[1:]))"
    if plan is not None:
        code = f"import faults; faults.install({plan!r}); {code}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH")) if p)}
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.slow
def test_cli_sweep_exits_3_on_a_crashed_trial_and_resume_reruns_it_to_one_row_per_trial(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    args = ["sweep", str(path), "--out", str(out), "--workers", "2", "--rrd", "none"]
    plan = plan_for(tmp_path, always=[2])
    proc = cli(args, plan)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 3, proc.stderr
    assert f"1 of 8 trials have no result: 1 crashed (first: trial 2: {CRASHED}); rerun them with --resume" in (
        proc.stderr
    )
    rows = sorted(read_results(out / "results.csv"), key=lambda r: r["index"])
    assert len(rows) == 8 and rows[2]["status"] == "crashed" and faults.runs(plan, 2) == 2
    assert "of 8 trials passed" in proc.stdout
    resumed = cli([*args, "--resume"])
    assert resumed.returncode == 0, resumed.stderr
    assert data_lines(out / "results.csv") == 8
    rows = read_results(out / "results.csv")
    assert {r["status"] for r in rows} <= {"completed", "failed"}
    assert "of 8 trials passed" in resumed.stdout
    assert ": 8 trials, base" in (out / "summary.md").read_text()


def test_cli_margin_exits_3_when_a_replicate_crashed_and_says_so(tmp_path):
    path = margin_sweep(tmp_path, replicates=2, pass_rate=0.5, high=0.5, resolution=0.25)
    out = tmp_path / "out"
    plan = plan_for(tmp_path, always=[1])
    proc = cli(["margin", str(path), "--out", str(out), "--workers", "2"], plan)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 3, proc.stderr
    assert "margin replicates have no result (counted as failing); first at 0: " + CRASHED in proc.stderr
    assert "1 replicates had no result" in (out / "margins.md").read_text()


def worker_pids(parent: int) -> list[int]:
    """The multiprocessing workers of process ``parent`` (not its resource tracker), from /proc."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and b"spawn_main" in cmdline:
            pids.append(int(entry.name))
    return pids


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the workers in /proc")
def test_cli_sweep_a_worker_sigkilled_mid_sweep_costs_no_trial(tmp_path):
    """The issue's scenario: a 204-trial sweep on 2 workers, one worker SIGKILLed while trials run."""
    path = tmp_path / "long.toml"
    path.write_text(SWEEP.replace("trials = 2", "trials = 100"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "nlmpc_mj.cli", "sweep", str(path), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen([*cmd, "--rrd", "none"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = out / "results.csv"
    deadline = time.monotonic() + 120
    while (not results.exists() or data_lines(results) < 20) and time.monotonic() < deadline:
        time.sleep(0.1)
    workers = worker_pids(proc.pid)
    assert len(workers) == 2
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert data_lines(results) == 204
    rows = read_results(results)
    assert sorted(r["index"] for r in rows) == list(range(204))
    assert {r["status"] for r in rows} <= {"completed", "failed"}
