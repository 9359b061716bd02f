"""MuJoCo's warnings: counted into metrics.json, one summary line on stderr, no MUJOCO_LOG.TXT; the counts are
those MuJoCo itself prints when its default handler is left in place."""

import csv
import json
import subprocess
import sys
from collections import Counter

import mujoco
import pytest

from nlmpc_mj.plants import mujoco_log

PUSH = "plant.mismatch.push={time=1.0, force=[1e6, 0.0], duration=0.1}"
"""An absurd push: a million newtons on a 1 kg robot, which blows the simulation up."""
OVERRIDES = ["duration=2.0", PUSH]
MESSAGE = "Linesearch objective is not convex"
"""A message without a counter in mjData.warning (the wording is only a sample: the tests do not need MuJoCo
to print it)."""


def test_the_warnings_mujoco_counts_itself_are_left_to_its_counters():
    # Each warning mjData.warning counts, in the wording of the MuJoCo installed, with MuJoCo's time suffix.
    for name, value in mujoco.mjtWarning.__members__.items():
        if name != "mjNWARNING":
            text = mujoco.mju_warningText(int(value), 12)
            assert mujoco_log.message_key(f"{text} Time = 1.0220.") is None, name
    assert mujoco_log.message_key(f"{MESSAGE}") == MESSAGE
    assert mujoco_log.message_key("Some warning. Time = 3.5000.") == "Some warning."


def test_a_capture_counts_the_messages_of_its_thread_and_nothing_else_is_lost(capsys):
    capture = mujoco_log.Capture()
    with capture:
        for _ in range(3):
            mujoco_log.on_warning(MESSAGE)
        for i in range(mujoco_log.MAX_KINDS + 5):
            mujoco_log.on_warning(f"kind {i}")
    mujoco_log.on_warning("outside")  # MuJoCo used outside a plant: printed as MuJoCo would
    assert capture.counts[MESSAGE] == 3
    assert len(capture.counts) == mujoco_log.MAX_KINDS + 1 and capture.counts[mujoco_log.OTHER] == 6
    assert capsys.readouterr().err == "MuJoCo warning: outside\n"


@pytest.mark.slow
def test_an_absurd_push_gives_one_warning_line_counts_in_metrics_and_no_log_file(tmp_path):
    captured, default = tmp_path / "captured", tmp_path / "default"
    captured.mkdir()
    default.mkdir()
    args = ["run", "--no-rrd", "--no-figure", "--out", "out"] + [a for o in OVERRIDES for a in ("--set", o)]
    proc = subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", *args], cwd=captured, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 1, proc.stderr  # the run failed: the robot was thrown off the floor
    lines = proc.stderr.splitlines()
    warned = [line for line in lines if "warning" in line.lower()]
    assert len(warned) == 1 and warned[0].startswith("warning: ") and "MuJoCo warnings" in warned[0], proc.stderr
    assert warned[0].endswith("; counts in metrics.json (warnings)")
    assert sorted(p.name for p in captured.iterdir()) == ["out"]  # no MUJOCO_LOG.TXT
    metrics = json.loads((captured / "out" / "metrics.json").read_text())
    physics = metrics["warnings"]["physics"]
    counted = {k: v for k, v in physics.items() if k.startswith("mjWARN_")}
    messages = {k: v for k, v in physics.items() if not k.startswith("mjWARN_")}
    # Which warnings a blow-up raises depends on the MuJoCo version; that they are all counted, in one place,
    # does not: the counters' kinds, and every other message by its text.
    assert counted and counted == metrics["physics_warnings"]
    assert messages == metrics["physics_messages"]
    assert f"{sum(physics.values())} MuJoCo warnings" in warned[0]

    # The same run with MuJoCo's own handler left in place: what it prints, and its log file.
    script = (
        "from nlmpc_mj import load_config, run_experiment\n"
        "from nlmpc_mj.plants import mujoco_log\n"
        "mujoco_log.install = lambda: None\n"
        f"run_experiment(load_config('mujoco/fig07_exponential', {OVERRIDES!r}))\n"
    )
    own = subprocess.run([sys.executable, "-c", script], cwd=default, capture_output=True, text=True, timeout=300)
    assert own.returncode == 0, own.stderr
    output = (own.stdout + own.stderr).splitlines()
    printed = [line.removeprefix("WARNING: ") for line in output if line.startswith("WARNING: ")]
    keys = [mujoco_log.message_key(line) for line in printed]
    # Every message MuJoCo printed that has no counter is counted as often as it was printed ...
    assert Counter(k for k in keys if k is not None) == Counter(messages)
    # ... and mjData.warning's kinds: MuJoCo prints the first of each, the counters hold them all.
    first = [line for line, key in zip(printed, keys, strict=True) if key is None]
    assert len(first) == len(counted)
    assert (default / "MUJOCO_LOG.TXT").exists()  # what the capture keeps out of the working folder


@pytest.mark.slow
def test_a_sweeps_workers_keep_mujocos_warnings_off_its_stderr(tmp_path):
    """Trials run in worker processes, which install the same handler: a sweep of absurd pushes prints its
    progress and its summary, no MuJoCo warning, and writes no MUJOCO_LOG.TXT."""
    (tmp_path / "push.toml").write_text(
        'name = "push"\nbase = "mujoco/fig07_exponential"\n[set]\nduration = 2.0\n[grid]\n'
        '"plant.mismatch.push" = [{time = 1.0, force = [1e6, 0.0], duration = 0.1}, '
        "{time = 1.0, force = [-1e6, 0.0], duration = 0.1}]\n"
    )
    proc = subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", "sweep", "push.toml", "--workers", "1", "--out", "out", "--rrd", "none"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "0 of 2 trials passed" in proc.stdout
    assert "WARNING" not in proc.stderr
    # One line for the whole sweep, its total the sum of the per-trial counts in results.csv.
    rows = list(csv.DictReader((tmp_path / "out" / "results.csv").open()))
    counted = {kind for r in rows for kind in json.loads(r["physics_warning_counts"])}
    assert counted and not any(kind in proc.stderr for kind in counted if not kind.startswith("mjWARN_"))
    total = sum(int(r["physics_warning_total"]) for r in rows)
    assert total > 0 and all(int(r["physics_warning_total"]) > 0 for r in rows)
    assert all(sum(json.loads(r["physics_warning_counts"]).values()) == int(r["physics_warning_total"]) for r in rows)
    warned = [line for line in proc.stderr.splitlines() if "warning" in line.lower()]
    assert warned == [
        f"warning: {total} MuJoCo warnings in 2 trials; counts per trial in results.csv "
        "(solver_warning_total, physics_warning_total)"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "push.toml"]
