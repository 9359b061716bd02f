"""Plug-in controllers (``controller.type = "module:attr"``): through the CLI from another folder, against
``simulate`` called directly, in the recording, and each bad plug-in as a one-line config error."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from plugin_example import write_plugin

import nlmpc_mj
from nlmpc_mj import ConfigError, load_config
from nlmpc_mj.loop import build_controller


@pytest.fixture(autouse=True)
def fresh_modules():
    """Each test writes its own plug-in modules of the same names: import them anew (Python caches modules)."""
    yield
    names = ("gotogoal", "recorded", "otherctrl", "broken", "picky", "exiter", "fixed", "counted", "typed", "plain")
    for name in names:
        sys.modules.pop(name, None)


COMPARED = ("status", "final_position_error", "final_heading_error", "integrated_error", "integrated_position_error")


def cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def load_and_build(path, overrides=()):
    """The config and its controller, as a run builds it (a plug-in is built only then)."""
    cfg = load_config(path, list(overrides))
    return cfg, build_controller(cfg)[1]


def direct(path, overrides=()):
    """The metrics of the plug-in's experiment, composed by hand from the exported pieces."""
    cfg = load_config(path, list(overrides))
    reference = nlmpc_mj.make_reference(cfg.reference, cfg.duration + 10.0)
    controller = nlmpc_mj.make_controller(cfg, reference)
    plant = nlmpc_mj.make_plant(cfg)
    return nlmpc_mj.simulate(cfg, plant, controller, reference, nlmpc_mj.NullLogger()).metrics


def test_a_plugin_converges_as_its_closed_loop_says(tmp_path):
    """The polar go-to-goal law gives rho' = -k_rho rho cos(alpha), so rho(T) >= rho(0) exp(-k_rho T): the
    run reaches the goal at about that rate, and not faster."""
    metrics = direct(write_plugin(tmp_path))
    assert metrics["status"] == "completed"
    floor = math.hypot(-0.5, 0.5) * math.exp(-1.0 * 6.0)
    assert 0.9 * floor <= metrics["final_position_error"] <= 3 * floor


def test_the_cli_runs_a_plugin_from_another_folder_as_simulate_does(tmp_path):
    path = write_plugin(tmp_path / "mine")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = cli("run", path, "--out", tmp_path / "out", "--no-figure", cwd=elsewhere)
    assert done.returncode == 0, done.stderr
    written = json.loads((tmp_path / "out" / "metrics.json").read_text())
    expected = direct(path)
    assert {k: written[k] for k in COMPARED} == {k: expected[k] for k in COMPARED}
    assert written["config"]["controller"]["type"] == "gotogoal:GoToGoal"
    assert written["config"]["controller"]["params"] == {"k_rho": 1.0, "k_alpha": 3.0, "k_beta": -1.5}
    assert (tmp_path / "out" / "recording.rrd").stat().st_size > 10_000


def test_params_from_set_reach_the_plugin(tmp_path):
    path = write_plugin(tmp_path)
    slow = direct(path, ["controller.params.k_rho=0.5", "controller.params.k_alpha=2.0"])
    fast = direct(path)
    floor = math.hypot(-0.5, 0.5) * math.exp(-0.5 * 6.0)
    assert slow["final_position_error"] >= 0.9 * floor > fast["final_position_error"]


def test_a_plugin_that_raises_during_the_run_ends_it_as_an_error(tmp_path):
    path = write_plugin(tmp_path)
    metrics = direct(path, ["controller.type=gotogoal:raises_later", "controller.params={}"])
    assert metrics["status"] == "error"
    assert metrics["failure_reason"] == "RuntimeError: the plug-in broke at t = 1 s"


@pytest.mark.parametrize(
    ("override", "key", "problem"),
    [
        (
            "controller.type=nosuchmodule:X",
            "controller.type",
            "module 'nosuchmodule' does not import: ModuleNotFoundError",
        ),
        ("controller.type=broken:X", "controller.type", "module 'broken' does not import: SyntaxError"),
        ("controller.type=gotogoal:Nope", "controller.type", "has no attribute 'Nope'"),
        ("controller.type=gotogoal:NOT_CALLABLE", "controller.type", "gotogoal:NOT_CALLABLE is a int, not callable"),
        ("controller.type=gotogoal:NoCompute", "controller.type", "returned a NoCompute without a compute(t, state)"),
        (
            "controller.params.k_gamma=1.0",
            "controller.params.k_gamma",
            "gotogoal:GoToGoal takes no keyword 'k_gamma'; valid keys: k_alpha, k_beta, k_rho",
        ),
        ("controller.params.k_rho=[1]", "controller.params.k_rho", "expected a number, got [1]"),
        ("controller.type=go-to:X", "controller.type", "is not module:attr"),
        ("controller.type=mpc", "controller.type", "unknown type 'mpc'; valid: nlmpc, linearised, samson, astolfi"),
    ],
)
def test_a_bad_plugin_is_a_one_line_config_error(tmp_path, override, key, problem):
    path = write_plugin(tmp_path)
    (tmp_path / "broken.py").write_text("def f(:\n")
    if key == "controller.type":  # a plug-in of other keywords than the file's GoToGoal
        path.write_text(path.read_text().replace("k_rho = 1.0\nk_alpha = 3.0\nk_beta = -1.5\n", ""))
    with pytest.raises(ConfigError) as info:
        load_and_build(path, [override])
    assert info.value.key == key
    assert problem in info.value.problem
    assert "\n" not in str(info.value)
    done = cli("run", path, "--set", override, "--out", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith(f"error: --set {override}") and problem in done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


def test_params_are_for_plugins(tmp_path):
    with pytest.raises(ConfigError, match=r"controller\.params: is for plug-ins; nlmpc takes its settings"):
        load_config("paper/fig07_exponential", ["controller.params.k=1"])


def test_plugin_path_is_searched_first(tmp_path):
    """A module in controller.plugin_path (relative to the config file) is found before the config's folder."""
    path = write_plugin(tmp_path)
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "otherctrl.py").write_text(
        "from gotogoal import GoToGoal\n\nclass Slow(GoToGoal):\n"
        "    def __init__(self, config, reference):\n        super().__init__(config, reference, k_rho=0.5)\n"
    )
    text = path.read_text().replace('type = "gotogoal:GoToGoal"', 'type = "otherctrl:Slow"\nplugin_path = ["lib"]')
    text = text.replace("[controller.params]\nk_rho = 1.0\nk_alpha = 3.0\nk_beta = -1.5\n", "")
    path.write_text(text)
    cfg = load_config(path)
    assert cfg.controller.plugin_path[:2] == (str((tmp_path / "lib").resolve()), str(tmp_path.resolve()))
    metrics = direct(path)
    assert metrics["final_position_error"] >= 0.9 * math.hypot(-0.5, 0.5) * math.exp(-0.5 * 6.0)


def test_a_plugin_record_reaches_the_trace(tmp_path):
    """A plug-in that returns solve records: they are kept like the NLMPC's (the loop does not care who made them)."""
    path = write_plugin(tmp_path)
    (tmp_path / "recorded.py").write_text(
        "import numpy as np\nfrom gotogoal import GoToGoal\nfrom nlmpc_mj import SolveRecord\n\n"
        "class Recorded(GoToGoal):\n    def compute(self, t, state):\n        u, _ = super().compute(t, state)\n"
        "        plan = np.repeat(state[None, :], 3, axis=0)\n"
        "        return u, SolveRecord(True, 'ok', 1, 1e-4, float(np.dot(u, u)), plan, np.repeat(u[None, :], 2, 0))\n"
    )
    cfg = load_config(path, ["controller.type=recorded:Recorded", "controller.params={}"])
    result = nlmpc_mj.run_experiment(cfg)
    records = result.control.records
    assert all(r is not None and r.success for r in records)
    assert records[0].cost == pytest.approx(float(np.dot(result.control.command[0], result.control.command[0])))
    assert result.metrics["solver_failures"] == 0


def test_the_docs_example_runs_as_written(tmp_path):
    """docs/plugins.md: its plug-in module and its TOML, written as they stand, converge on the kinematic plant."""
    from paths import ROOT

    text = (ROOT / "docs" / "plugins.md").read_text()
    module = text.split("```python\n", 1)[1].split("```", 1)[0]
    experiment = text.split("```toml\n", 1)[1].split("```", 1)[0]
    (tmp_path / "gotogoal.py").write_text(module)
    (tmp_path / "gotogoal.toml").write_text(experiment)
    metrics = direct(tmp_path / "gotogoal.toml", ["plant.type=kinematic"])
    floor = math.hypot(-0.5, 0.5) * math.exp(-1.0 * 6.0)
    assert metrics["status"] == "completed" and 0.9 * floor <= metrics["final_position_error"] <= 3 * floor


def test_a_params_value_the_plugin_rejects_names_the_override(tmp_path):
    """The callable's own ValueError for a value given by --set is reported against that --set."""
    path = write_plugin(tmp_path)
    (tmp_path / "picky.py").write_text(
        "from gotogoal import GoToGoal\n\nclass Picky(GoToGoal):\n"
        "    def __init__(self, config, reference, k_rho=1.0, **rest):\n"
        "        if k_rho > 5:\n            raise ValueError(f'k_rho: must be <= 5, got {k_rho}')\n"
        "        super().__init__(config, reference, k_rho=k_rho, **rest)\n"
    )
    cfg = load_config(path, ["controller.type=picky:Picky", "controller.params.k_rho=9.0"])  # not built yet
    with pytest.raises(ConfigError) as info:
        build_controller(cfg)
    assert info.value.override == "controller.params.k_rho=9.0"
    assert (
        info.value.problem == "picky:Picky(config, reference, **params) raised ValueError: k_rho: must be <= 5, got 9.0"
    )


def test_a_plugin_that_raises_with_an_observer_ends_the_run_as_an_error(tmp_path):
    """The run's own error, not a failure of the estimation metrics (one more estimate than samples)."""
    path = write_plugin(tmp_path)
    metrics = direct(
        path,
        [
            "controller.type=gotogoal:raises_later",
            "controller.params={}",
            "controller.delay_compensation=true",
            "controller.assumed_delay=0.0",
        ],
    )
    assert metrics["status"] == "error"
    assert metrics["failure_reason"] == "RuntimeError: the plug-in broke at t = 1 s"
    assert metrics["estimation"]["estimator_failures"] == 0


def test_a_plugin_that_exits_on_import_is_a_config_error(tmp_path):
    path = write_plugin(tmp_path)
    (tmp_path / "exiter.py").write_text("import sys\nsys.exit(0)\n")
    done = cli("run", path, "--set", "controller.type=exiter:X", "--out", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2
    assert "module 'exiter' does not import: SystemExit" in done.stderr and done.stderr.count("\n") == 1


FIXED = """
class Fixed:
    dt = 0.05

    def __init__(self, config, reference):
        pass

    def compute(self, t, state):
        return [0.0, 0.0], None
"""


@pytest.mark.parametrize(
    ("overrides", "source", "override"),
    [
        (["controller.type=fixed:Fixed", "controller.params={}", "controller.dt=0.1"], "--set", "controller.dt=0.1"),
        (["controller.type=fixed:Fixed", "controller.params={}"], "file", None),
    ],
)
def test_a_plugins_dt_other_than_the_configs_is_blamed_on_what_gave_it(tmp_path, overrides, source, override):
    """The plug-in runs at 0.05 s whatever the config says: the contract is checked when the run builds it, against
    the --set that gave controller.dt, else the file (which gives 0.05 here: then the file's dt is right, so the
    file is changed to 0.1)."""
    path = write_plugin(tmp_path)
    (tmp_path / "fixed.py").write_text(FIXED)
    if source == "file":
        path.write_text(path.read_text().replace("dt = 0.05", "dt = 0.1"))
    cfg = load_config(path, overrides)  # the loader builds nothing: the config is valid as data
    with pytest.raises(ConfigError) as info:
        build_controller(cfg)
    assert info.value.key == "controller.dt" and info.value.override == override
    assert info.value.source == ("--set" if override else str(path))
    assert info.value.problem == "fixed:Fixed returned a controller with dt 0.05 s, not controller.dt (0.1 s)"


COUNTED = """
import os
from gotogoal import GoToGoal


class Counted(GoToGoal):
    def __init__(self, config, reference, log="", **gains):
        with open(log, "a") as handle:
            handle.write(f"{os.getpid()}\\n")
        super().__init__(config, reference, **gains)
"""


def test_a_run_builds_its_plugin_once_and_the_loader_never(tmp_path):
    path = write_plugin(tmp_path)
    (tmp_path / "counted.py").write_text(COUNTED)
    log = tmp_path / "builds.log"
    overrides = ["controller.type=counted:Counted", f"controller.params.log={str(log)!r}"]
    cfg = load_config(path, overrides)
    assert not log.exists()  # loading checked the params against the signature, and built nothing
    nlmpc_mj.run_experiment(cfg)
    assert len(log.read_text().splitlines()) == 1
    done = cli(
        "run", path, *[a for o in overrides for a in ("--set", o)], "--out", tmp_path / "out", "--no-rrd", cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert len(log.read_text().splitlines()) == 2  # the CLI's run: one build more


def test_a_sweep_builds_a_plugin_once_per_trial(tmp_path):
    """Loading the sweep (its probes of every key) builds nothing; each trial builds its controller once."""
    from nlmpc_mj.robustness.runner import run_sweep
    from nlmpc_mj.robustness.spec import load_sweep, trials

    write_plugin(tmp_path)
    (tmp_path / "counted.py").write_text(COUNTED)
    log = tmp_path / "builds.log"
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(
        f'base = "gotogoal.toml"\nseed = 1\n[controllers]\nc = {{ "controller.type" = "counted:Counted", '
        f'"controller.params" = {{ log = {str(log)!r} }} }}\n[grid]\n"plant.mismatch.sensor_noise_std" = '
        "[[0.0, 0.0, 0.0], [0.001, 0.001, 0.002], [0.002, 0.002, 0.004]]\n"
    )
    sweep = load_sweep(sweep_file)
    assert not log.exists()
    (tmp_path / "out").mkdir()
    with executor_inline() as pool:
        rows = run_sweep(sweep, trials(sweep), pool, tmp_path / "out" / "results.csv", rrd_mode="none")
    assert [r["status"] for r in rows] == ["completed"] * 3
    assert len(log.read_text().splitlines()) == 3


def executor_inline():
    """A pool of one worker process: the trials' configs cross a process boundary, pickled."""
    from nlmpc_mj.robustness.runner import executor

    return executor(1)


TYPED = """
from dataclasses import dataclass, field

from gotogoal import GoToGoal
from nlmpc_mj.config.options import doc


class Typed(GoToGoal):
    @dataclass(frozen=True)
    class Params:
        k_rho: float = field(default=1.0, metadata=doc("Gain on the distance, in [1/s].", positive=True))
        k_alpha: float = 3.0
        k_beta: float = -1.5

    def __init__(self, config, reference, **params):
        self.received = params
        super().__init__(config, reference, **params)
"""


@pytest.mark.parametrize(
    ("override", "key", "problem"),
    [
        ("controller.params.k_rho=-1.0", "controller.params.k_rho", "must be > 0, got -1.0"),
        ("controller.params.k_rho=true", "controller.params.k_rho", "expected a number, got True"),
        ("controller.params.k_gamma=1.0", "controller.params.k_gamma", "takes no keyword 'k_gamma'"),
    ],
)
def test_a_plugins_params_dataclass_is_checked_by_the_converter(tmp_path, override, key, problem):
    """A Params dataclass with a constraint in its metadata: the loader's one-line error, at the key, against the
    --set that gave it, before anything is built (the CLI writes nothing)."""
    path = write_plugin(tmp_path)
    (tmp_path / "typed.py").write_text(TYPED)
    with pytest.raises(ConfigError) as info:
        load_config(path, ["controller.type=typed:Typed", override])
    assert (info.value.key, info.value.override) == (key, override)
    assert problem in info.value.problem
    done = cli(
        "run", path, "--set", "controller.type=typed:Typed", "--set", override, "--out", tmp_path / "o", cwd=tmp_path
    )
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and problem in done.stderr
    assert not (tmp_path / "o").exists()


def test_a_plugin_receives_its_checked_params_as_plain_keywords(tmp_path):
    """An integer given for a float parameter arrives as a float; the plug-in is called with keywords, not an
    instance of its Params (a config pickles to workers that cannot import the plug-in's module yet)."""
    path = write_plugin(tmp_path)
    (tmp_path / "typed.py").write_text(TYPED)
    cfg = load_config(path, ["controller.type=typed:Typed", "controller.params.k_rho=2"])
    assert dict(cfg.controller.params) == {"k_rho": 2.0, "k_alpha": 3.0, "k_beta": -1.5}
    built = build_controller(cfg)[1]
    assert built.received == {"k_rho": 2.0, "k_alpha": 3.0, "k_beta": -1.5}
    assert type(built.received["k_rho"]) is float


def test_a_plugin_of_todays_contract_gets_its_params_as_toml_gives_them(tmp_path):
    """Keywords checked from the signature reach the plug-in as plain TOML values (lists and dicts, numbers as
    annotated), and an annotation the converter has no rule for (np.ndarray, dict[str, float]) is unchecked."""
    (tmp_path / "plain.py").write_text(
        "import numpy as np\n"
        "class Plain:\n"
        "    def __init__(self, config, reference, gains=(1.0, 2.0), weights: np.ndarray = None,\n"
        "                 extra: dict[str, float] = None, k: float = 1.0):\n"
        "        self.dt = config.controller.dt\n"
        "        self.seen = {'gains': gains, 'weights': weights, 'extra': extra, 'k': k}\n"
        "    def compute(self, t, state):\n"
        "        return np.zeros(2), None\n"
    )
    text = (
        '[controller]\ntype = "plain:Plain"\n[controller.params]\n'
        "gains = [3.0, 4.0]\nweights = [1.0, 2.0]\nextra = {a = 2}\nk = 2\n"
    )
    (tmp_path / "plain.toml").write_text(text)
    _, controller = load_and_build(tmp_path / "plain.toml")
    seen = controller.seen
    assert seen == {"gains": [3.0, 4.0], "weights": [1.0, 2.0], "extra": {"a": 2}, "k": 2.0}
    assert type(seen["gains"]) is list and type(seen["extra"]) is dict and type(seen["k"]) is float
    with pytest.raises(ConfigError, match=r'--set controller\.params\.k="x": expected a number'):
        load_config(tmp_path / "plain.toml", ['controller.params.k="x"'])
