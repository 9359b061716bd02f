"""``nlmpc-mj falsify``: its outputs, a counterexample that ``nlmpc-mj run`` reproduces bit for bit, the same
falsify.json on 1 and 2 workers, and bad input (one line, exit 2, nothing written)."""

import dataclasses
import json
import math

import pytest
from falsify_problems import BOUND, SWEEP, write_problem

from nlmpc_mj.cli import main
from nlmpc_mj.config.load import load_config
from nlmpc_mj.falsification.evaluate import point_config
from nlmpc_mj.robustness.spec import load_sweep

ROA = """
name = "roa"
base = "paper/fig07_exponential"
set = { duration = 10.0 }
[controllers]
nlmpc = {}
[search]
"initial_state" = { low = [-2.0, -2.0, -3.14159], high = [2.0, 2.0, 3.14159] }
"""
"""Fig. 7's NLMPC on the kinematic plant for 10 s from starts within 2 m of the goal: from some it never moves."""


def falsify(path, out, *extra):
    return main(["falsify", str(path), "--out", str(out), *extra])


def test_fig07_has_a_start_from_which_it_never_moves_and_run_reproduces_it(tmp_path, capsys):
    """The counterexample is a start whose final error is its initial distance (the robot never moved: an
    independent fact), and running counterexample.toml gives the same metrics, bit for bit."""
    path = tmp_path / "roa.toml"
    path.write_text(ROA)
    out = tmp_path / "out"
    args = ["--optimizer", "random", "--seed", "1", "--budget", "40", "--nearest-budget", "0", "--workers", "2"]
    assert falsify(path, out, *args) == 0
    data = json.loads((out / "falsify.json").read_text())
    found = data["controllers"]["nlmpc"]
    assert found["falsified"] and found["replayed"] and found["nearest"] is None
    assert found["simulations"] == len(found["robustness"]) and found["simulations"] < 40
    x, y, _ = found["best"]["values"]["initial_state"]
    assert found["best"]["robustness"] == pytest.approx(0.05 - math.hypot(x, y), abs=1e-9)  # it never moved
    assert (out / found["recording"]).stat().st_size > 0
    loaded = load_config(out / found["counterexample"])
    searched = point_config(load_sweep(path), "nlmpc", found["best"]["values"])
    assert loaded == dataclasses.replace(searched, name=loaded.name, description=loaded.description)
    run_out = tmp_path / "run"
    assert main(["run", str(out / found["counterexample"]), "--out", str(run_out), "--no-rrd", "--no-figure"]) == 0
    metrics = json.loads((run_out / "metrics.json").read_text())
    assert 0.05 - metrics["final_position_error"] == found["best"]["robustness"]  # bit for bit
    assert "falsified in" in capsys.readouterr().out


def test_counterexample_toml_loads_as_the_searched_config(tmp_path):
    problem = write_problem(tmp_path / "p")
    out = tmp_path / "out"
    assert (
        falsify(problem, out, "--optimizer", "random", "--seed", "2", "--controllers", "still", "--workers", "1") == 0
    )
    data = json.loads((out / "falsify.json").read_text())
    found = data["controllers"]["still"]
    assert list(data["controllers"]) == ["still"]
    sweep = load_sweep(problem)
    for name, values in (("counterexample", found["best"]["values"]), ("nearest", found["nearest"]["values"])):
        loaded = load_config(out / "still" / f"{name}.toml")
        searched = point_config(sweep, "still", values)
        # a loaded file's plug-in path gains that file's folder and the working directory, as any file's does
        searched = dataclasses.replace(searched, name=loaded.name, description=loaded.description)
        searched = dataclasses.replace(
            searched, controller=dataclasses.replace(searched.controller, plugin_path=loaded.controller.plugin_path)
        )
        assert loaded == searched
    near = found["nearest"]
    assert near["robustness"] < 0 and near["status"] == "completed"
    assert near["distance"] == pytest.approx(math.sqrt(sum(v * v for v in near["offsets"].values())))
    assert near["requirements"]["pass"] == pytest.approx(BOUND - math.hypot(*near["values"]["initial_state"][:2]))


@pytest.mark.parametrize("optimizer", ["random", "cmaes", "tpe"])
def test_falsify_json_is_the_same_on_1_and_2_workers(tmp_path, capsys, optimizer):
    problem = write_problem(tmp_path / "p")
    texts = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        args = ["--optimizer", optimizer, "--seed", "2", "--budget", "40", "--nearest-budget", "12"]
        args += ["--controllers", "still,raises"]
        assert falsify(problem, out, *args, "--workers", str(workers)) == 3  # raises' runs: no result
        texts.append((out / "falsify.json").read_text())
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "simulations have no result" in err and "outside the circle" in err
    assert texts[0] == texts[1]
    found = json.loads(texts[0])["controllers"]
    assert found["still"]["falsified"] is True and found["raises"]["falsified"] is False
    assert found["raises"]["failed_evaluations"] and found["still"]["failed_evaluations"] == []


@pytest.mark.parametrize(
    ("edit", "extra", "words"),
    [
        (("high = [1.0, 1.0, 3.0]", "high = [1.0, -1.0, 3.0]"), [], "search.initial_state: empty range"),
        (("high = [1.0, 1.0, 3.0]", "high = [1.0, -2.0, 3.0]"), [], "search.initial_state: inverted range"),
        (("initial_state = {", '"plant.mismatch.nope" = { low = 0.0, high = 1.0 }\nx = {'), [], "unknown key"),
        (("[search]", '[requirements]\nbad = "always[0,0.4](position_error <"\n[search]'), [], "requirements.bad"),
        (("[search]", '[requirements]\nodd = "always[0,0.4](nonsense < 1.0)"\n[search]'), [], "requirements.odd"),
        (None, ["--budget", "0"], "--budget: must be >= 1"),
        (None, ["--optimizer", "annealing"], "valid: random, cmaes, tpe"),
        (None, ["--controllers", "still,other"], "no controller 'other'"),
        (None, ["--nearest-budget", "-1"], "--nearest-budget: must be >= 0"),
        (None, ["--seed", "-1"], "--seed: must be >= 0"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, edit, extra, words):
    text = SWEEP if edit is None else SWEEP.replace(*edit)
    problem = write_problem(tmp_path / "p", text)
    out = tmp_path / "out"
    assert falsify(problem, out, *extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and words in err and err.count("\n") == 1
    assert not out.exists()


def test_an_unwritable_out_is_exit_2(tmp_path, capsys):
    problem = write_problem(tmp_path / "p")
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert falsify(problem, blocker / "out") == 2
    assert "not a directory" in capsys.readouterr().err


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_ends_the_search_with_130_and_nothing_written(tmp_path, sig):
    """A search that cannot end soon (a box around fig. 7's pose, from which it converges, and a large budget):
    signalled once its workers run, it exits 130 with nothing written."""
    import signal
    import subprocess
    import sys
    import time

    psutil = pytest.importorskip("psutil")
    path = tmp_path / "near.toml"
    path.write_text(
        ROA.split("[search]")[0]
        + '[search]\n"initial_state" = { low = [-0.55, 0.45, 0.95], high = [-0.45, 0.55, 1.05] }\n'
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "nlmpc_mj.cli", "falsify", str(path), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen([*cmd, "--optimizer", "random", "--budget", "100000"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not psutil.Process(proc.pid).children() and time.monotonic() < deadline:  # the pool: searching
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert not out.exists()
