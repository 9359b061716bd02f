"""The closed loop's check of every ``compute`` result (nlmpc_mj/loop.py, ``controllers.base.check_output``):
a plug-in that returns a bad output at a known sample ends the run there as ``error``, with one line naming
the controller, the sample and the problem; metrics.json, the trajectory so far and the figure are written,
and ``nlmpc-mj run`` exits 1 with that line on stderr. An unexpected exception keeps its traceback in error.txt."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from plugin_example import write_plugin

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.controllers.base import ControllerOutputError, SolveRecord, check_output
from nlmpc_mj.outputs.files import write_outputs

AT = 20
"""The sample at which the plug-in misbehaves: its 21st call; at dt = 0.05 s, t = 1 s."""

BAD = f'''
import numpy as np
from gotogoal import GoToGoal


class Bad(GoToGoal):
    """The go-to-goal law, until its call number {AT} (counted from 0), which returns ``kind``'s bad output."""

    def __init__(self, config, reference, kind="nan"):
        super().__init__(config, reference)
        self.kind, self.calls = kind, 0

    def compute(self, t, state):
        command, record = super().compute(t, state)
        self.calls += 1
        if self.calls <= {AT}:
            return command, record
        return {{
            "three": lambda: (np.append(command, 0.0), None),
            "scalar": lambda: (0.5, None),
            "nan": lambda: (np.array([np.nan, 0.0]), None),
            "inf": lambda: (np.array([0.0, -np.inf]), None),
            "dict": lambda: (command, {{"success": True}}),
            "single": lambda: command,
            "bounds": lambda: (np.array([10.0, -30.0]), None),
        }}[self.kind]()


def raises(config, reference):
    class Raises(GoToGoal):
        def compute(self, t, state):
            return helper(t, super().compute(t, state))

    return Raises(config, reference)


def helper(t, out):
    if t >= 1.0:
        return {{}}["no such key"]
    return out
'''

CASES = {
    "three": "the input has shape (3,), expected (2,) [u, w]",
    "scalar": "the input has shape (), expected (2,) [u, w]",
    "nan": "the input is not finite: [nan, 0.0]",
    "inf": "the input is not finite: [0.0, -inf]",
    "dict": "the record is a dict ({'success': True}), expected a nlmpc_mj.SolveRecord or None",
    "single": "returned a ndarray (array([",  # a bare input, not a pair
}


@pytest.fixture(autouse=True)
def fresh_modules():
    """Each test writes its own plug-in modules of the same names: import them anew."""
    yield
    for name in ("gotogoal", "badout"):
        sys.modules.pop(name, None)


def plugin(tmp_path):
    path = write_plugin(tmp_path)
    (tmp_path / "badout.py").write_text(BAD)
    return path


def bad_config(path, kind):
    return load_config(path, ["controller.type=badout:Bad", f'controller.params={{kind = "{kind}"}}'])


@pytest.mark.parametrize("kind", sorted(CASES))
def test_a_bad_output_ends_the_run_at_its_sample_with_one_line_and_the_partial_outputs(tmp_path, kind):
    result = run_experiment(bad_config(plugin(tmp_path), kind))
    m = result.metrics
    assert m["status"] == "error"
    assert m["steps"] == AT and len(result.control.t) == AT  # samples 0 .. AT - 1 applied, AT not
    assert result.times[-1] == pytest.approx(AT * 0.05)  # the plant stopped where the sample began
    line = m["failure_reason"]
    assert line.startswith(f"Bad.compute at sample {AT} (t = 1 s): ") and "\n" not in line
    assert CASES[kind] in line
    assert result.traceback is None  # the line says it all
    out = tmp_path / "out"
    write_outputs(result, out)
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "metrics.json", "trajectory.csv"]
    assert json.loads((out / "metrics.json").read_text())["failure_reason"] == line
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert len(rows) == 1 + AT


def test_the_cli_prints_the_one_line_on_stderr_and_exits_1_with_the_partial_outputs(tmp_path):
    path = plugin(tmp_path)
    out = tmp_path / "out"
    args = ["run", path, "--set", "controller.type=badout:Bad", "--set", 'controller.params={kind = "nan"}']
    proc = subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", *map(str, args), "--out", str(out), "--no-rrd"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 1
    expected = f"error: Bad.compute at sample {AT} (t = 1 s): the input is not finite: [nan, 0.0]\n"
    assert proc.stderr == expected
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "metrics.json", "trajectory.csv"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "error" and metrics["steps"] == AT


def test_a_nan_at_the_first_sample_still_writes_the_outputs(tmp_path):
    """The run ends before any input applies: one pose, no sample; the files are still written."""
    path = plugin(tmp_path)
    text = (tmp_path / "badout.py").read_text().replace(f"self.calls <= {AT}", "self.calls <= 0")
    (tmp_path / "badout.py").write_text(text)
    result = run_experiment(bad_config(path, "nan"))
    assert result.metrics["status"] == "error" and result.metrics["steps"] == 0
    assert result.metrics["failure_reason"].startswith("Bad.compute at sample 0 (t = 0 s): the input is not finite")
    write_outputs(result, tmp_path / "out")
    rows = list(csv.reader((tmp_path / "out" / "trajectory.csv").open()))
    assert len(rows) == 1 and (tmp_path / "out" / "figure.png").read_bytes()[:4] == b"\x89PNG"


def test_a_plugins_input_outside_the_bounds_is_clipped_and_counted(tmp_path):
    """From sample AT on, [10, -30] is clipped to the bounds [2, -3]: the run goes on, counted."""
    cfg = bad_config(plugin(tmp_path), "bounds")
    result = run_experiment(cfg)
    m = result.metrics
    samples = round(cfg.duration / cfg.control_dt)
    assert m["status"] == "completed" and m["steps"] == samples
    assert m["inputs_clipped"] == samples - AT
    assert m["input_bound_violations"] == 0  # what was applied is within the bounds
    applied = np.array(result.control.command[AT:])
    assert np.all(applied == [cfg.controller.input_upper[0], cfg.controller.input_lower[1]])


def test_a_shipped_controllers_input_is_applied_as_returned():
    """The paper's unsaturated Astolfi law leaves the bounds on purpose (|u| reaches 11 m/s against 2): counted,
    not clipped."""
    m = run_experiment(load_config("paper/fig04_astolfi", ["duration=2.0"])).metrics
    assert m["status"] == "completed" and m["inputs_clipped"] == 0
    assert m["input_bound_violations"] > 0 and m["max_abs_input"][0] > 2.0


def test_an_unexpected_exception_keeps_its_traceback_in_error_txt(tmp_path):
    path = plugin(tmp_path)
    cfg = load_config(path, ["controller.type=badout:raises", "controller.params={}"])
    result = run_experiment(cfg)
    assert result.metrics["status"] == "error" and result.metrics["failure_reason"] == "KeyError: 'no such key'"
    assert result.metrics["steps"] == 20  # t = 1 s is sample 20
    out = tmp_path / "out"
    write_outputs(result, out, figure=False)
    text = (out / "error.txt").read_text()
    assert text.startswith("Traceback (most recent call last):") and text.rstrip().endswith("KeyError: 'no such key'")
    assert "in helper" in text and "badout.py" in text  # the plug-in's own frames
    # The next run into the same folder, without an error, leaves no stale error.txt.
    write_outputs(run_experiment(load_config(path)), out, figure=False)
    assert not (out / "error.txt").exists()


def record(**changes):
    plan = np.zeros((3, 3))
    return SolveRecord(True, "ok", 1, 1e-4, 0.0, plan, np.zeros((2, 2)), **changes)


@pytest.mark.parametrize(
    ("output", "problem"),
    [
        ((np.zeros(2), None), None),
        (([0.5, -1.0], record()), None),
        ((np.zeros((1, 2)), None), "the input has shape (1, 2), expected (2,) [u, w]"),
        ((np.array(["a", "b"]), None), "the input is a ndarray"),
        (("fast", None), "the input is a str ('fast'), expected an array [u, w] of numbers"),
        ((np.zeros(2), None, None), "returned a tuple ("),
        ((np.zeros(2), "ok"), "the record is a str ('ok'), expected a nlmpc_mj.SolveRecord or None"),
    ],
)
def test_check_output_accepts_the_protocol_and_names_each_problem(output, problem):
    lo, hi = np.array([-2.0, -3.0]), np.array([2.0, 3.0])
    if problem is None:
        checked = check_output(output, lo, hi, clip=True)
        assert checked.command.shape == (2,) and checked.command.dtype == float and not checked.clipped
        return
    with pytest.raises(ControllerOutputError) as info:
        check_output(output, lo, hi, clip=True)
    assert problem in str(info.value)


def test_check_output_clips_beyond_round_off_only():
    lo, hi = np.array([-2.0, -3.0]), np.array([2.0, 3.0])
    assert not check_output((np.array([2.0 + 1e-12, 0.0]), None), lo, hi, clip=True).clipped  # round-off: kept
    checked = check_output((np.array([2.1, -3.5]), None), lo, hi, clip=True)
    assert checked.clipped and checked.command.tolist() == [2.0, -3.0]
    assert check_output((np.array([2.1, 0.0]), None), lo, hi, clip=False).command.tolist() == [2.1, 0.0]


def test_in_a_sweep_a_bad_output_is_an_error_row_with_the_line_and_no_resume_advice(tmp_path):
    from nlmpc_mj.robustness.runner import exit_message, run_trial

    path = plugin(tmp_path)
    trial = {"index": 7, "controller": "bad", "level": "nominal", "seed": 1, "params": {}}
    config = load_config(path, ["controller.type=badout:Bad", 'controller.params={kind = "three"}'])
    row = run_trial(str(path), config, trial, 0.05, None)
    line = f"Bad.compute at sample {AT} (t = 1 s): the input has shape (3,), expected (2,) [u, w]"
    assert row["status"] == "error" and row["passed"] is False and row["error"] == line and row["steps"] == AT
    message = exit_message([row])
    assert message.startswith(f"1 of 1 trials have no result: 1 raised (first: trial 7: {line}); a rerun raises")
    assert "rerun them with --resume" not in message


def test_the_cli_keeps_an_unexpected_exceptions_traceback_off_the_console(tmp_path):
    path = plugin(tmp_path)
    out = tmp_path / "out"
    args = ["run", path, "--set", "controller.type=badout:raises", "--set", "controller.params={}", "--out", out]
    proc = subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", *map(str, args), "--no-rrd", "--no-figure"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 1
    assert proc.stderr == f"error: KeyError: 'no such key' (traceback in {out / 'error.txt'})\n"
    assert "Traceback (most recent call last):" in (out / "error.txt").read_text()
