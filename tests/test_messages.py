"""Errors that name their cause: a value from --set names the override, a problem between keys names the key
the user set (with what would be valid), and experiments load by name from the Python API as from the CLI."""

import random

import pytest
from paths import MUJOCO, PAPER

from nlmpc_mj import ConfigError, load_config
from nlmpc_mj.cli import main
from nlmpc_mj.config.checks import MAX_PLANT_STEPS
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP

FIG07 = str(MUJOCO / "fig07_exponential.toml")
FEASIBLE = str(MUJOCO / "fig07_feasible.toml")
MUJOCO_PLANT = '[plant]\ntype = "mujoco"\n'
LONGEST_RUN = f"must be <= {MAX_PLANT_STEPS * DEFAULT_TIMESTEP:g} s"
"""The duration bound at the default step (either plant's): MAX_PLANT_STEPS steps."""


def error(path, overrides=(), text=None):
    with pytest.raises(ConfigError) as info:
        load_config(path, list(overrides), text=text)
    assert "\n" not in info.value.one_line()
    return info.value


# (file or None for the text, text, overrides, the key to blame, the override it came from, a fragment of the
# problem). Each was reported against another key before: the derived check's own key.
MISATTRIBUTED = [
    (FIG07, None, ["duration=1e12"], "duration", "duration=1e12", LONGEST_RUN),
    (FIG07, None, ["controller.dt=0.3"], "controller.dt", "controller.dt=0.3", "must divide duration (10.0 s)"),
    (FIG07, None, ["controller.dt=20.0"], "controller.dt", "controller.dt=20.0", "must be <= duration (10.0 s)"),
    (FIG07, None, ["plant.timestep=0.003"], "plant.timestep", "plant.timestep=0.003", "must divide controller.dt"),
    (
        FIG07,
        None,
        ["controller.prediction_horizon=3"],
        "controller.prediction_horizon",
        "controller.prediction_horizon=3",
        "must be >= control_horizon (10), got 3",
    ),
    (
        FIG07,
        None,
        ["controller.prediction_horizon=1000"],
        "controller.prediction_horizon",
        "controller.prediction_horizon=1000",
        "overflows at weight_growth 2.0; must be <= 997",
    ),
    (FEASIBLE, None, ["controller.dt=0.02"], "controller.dt", "controller.dt=0.02", "must be longer for du_max"),
    (
        FEASIBLE,
        None,
        ['controller.type="samson"'],
        "controller.type",
        'controller.type="samson"',
        "samson cannot impose controller.lateral_accel_max",
    ),
    (
        None,
        '[controller]\ntype = "samson"\n',
        ['reference={type="circle"}'],
        "reference.type",
        'reference={type="circle"}',
        "stabilises a setpoint only, not a circle",
    ),
    (
        None,
        MUJOCO_PLANT + "[plant.mismatch]\ncomputation_delay = 0.1\n",
        ["controller.dt=0.05"],
        "controller.dt",
        "controller.dt=0.05",
        "must be >= plant.mismatch.computation_delay (0.1 s)",
    ),
    (
        None,
        MUJOCO_PLANT + "[plant.mismatch]\nfloor_slope = 3.0\n",
        ['plant.type="kinematic"'],
        "plant.type",
        'plant.type="kinematic"',
        "'kinematic' cannot apply plant.mismatch.floor_slope",
    ),
    (
        None,
        '[controller]\ntype = "samson"\nu_bounds = [0.5, 1.0]\n',
        ['controller.type="nlmpc"'],
        "controller.type",
        'controller.type="nlmpc"',
        "nlmpc needs controller.u_bounds to contain 0",
    ),
    (
        None,
        '[reference]\ntype = "velocity"\nu_r = "1/(13-t)"\n',
        ["duration=11.0"],
        "duration",
        "duration=11.0",
        "runs reference.u_r to t = 13 s",
    ),
    (FIG07, None, ['reference.type="circle"'], "reference.type", 'reference.type="circle"', "reference.pose"),
    (
        str(PAPER / "fig03_samson.toml"),  # a feedback law: dt defaults to the plant step
        None,
        ["plant.timestep=1000.0"],
        "plant.timestep",
        "plant.timestep=1000.0",
        "controller.dt defaults to it, and controller.dt must be <= duration (10.0 s)",
    ),
]


@pytest.mark.parametrize(("path", "text", "overrides", "key", "override", "fragment"), MISATTRIBUTED)
def test_a_problem_between_keys_names_the_key_the_user_set(path, text, overrides, key, override, fragment):
    exc = error(path or "x.toml", overrides, text)
    assert (exc.source, exc.key, exc.override) == ("--set", key, override)
    assert fragment in exc.problem
    assert exc.one_line().startswith(f"--set {override}: ")


def test_the_same_file_is_valid_without_the_override():
    for path, text, *_ in MISATTRIBUTED:
        assert load_config(path or "x.toml", text=text)


def test_a_plant_type_change_keeps_the_step():
    """Both plants default to DEFAULT_TIMESTEP: a --set plant.type keeps the step, so a file's controller.dt
    stays valid, and a file whose dt is no whole number of steps is its own problem, not the override's."""
    for plant_type in ("kinematic", "mujoco"):
        cfg = load_config("x.toml", [f'plant.type="{plant_type}"'], text="[controller]\ndt = 0.005\n")
        assert (cfg.plant.timestep, cfg.controller.dt) == (DEFAULT_TIMESTEP, 0.005)
    exc = error("x.toml", ['plant.type="mujoco"'], f"[controller]\ndt = {1.5 * DEFAULT_TIMESTEP}\n")
    assert (exc.source, exc.key, exc.override) == ("x.toml", "controller.dt", None)
    assert exc.problem.startswith(f"must be a whole multiple of plant.timestep ({DEFAULT_TIMESTEP})")


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("duration = 1e12\n", "duration", LONGEST_RUN),
        ("[plant]\ntimestep = 1e-9\n", "plant.timestep", "must be >= 1e-07 s"),  # the key the file gives
        ("duration = 10.3\n", "duration", "whole number of samples of controller.dt (0.2 s)"),
        ("[controller]\nprediction_horizon = 3\ncontrol_horizon = 5\n", "controller.control_horizon", "<= predict"),
    ],
)
def test_a_value_from_the_file_names_the_file(text, key, fragment):
    exc = error("exp.toml", text=text)
    assert (exc.source, exc.key, exc.override) == ("exp.toml", key, None)
    assert exc.one_line().startswith(f"exp.toml: {key}: ") and fragment in exc.problem


@pytest.mark.parametrize(
    ("overrides", "line"),
    [
        (["duration=-1"], "--set duration=-1: must be > 0, got -1.0"),
        (["plant.mismatch.push={time=-1.0}"], "--set plant.mismatch.push={time=-1.0}: plant.mismatch.push.time: "),
        (["controller.dt.x=1"], "--set controller.dt.x=1: controller.dt: 'dt' is not a table"),
        (["controller.dt"], "--set controller.dt: expected KEY=VALUE"),
        (["=1"], "--set =1: expected KEY=VALUE"),
        (["a..b=1"], "--set a..b=1: expected a dotted key, e.g. controller.dt, with no empty part"),
        ([".=1"], "--set .=1: expected a dotted key"),
    ],
)
def test_an_override_is_named_as_given(overrides, line):
    assert error(FIG07, overrides).one_line().startswith(line)


def test_the_last_override_of_a_key_is_the_one_named():
    exc = error(FIG07, ["duration=5.0", "duration=-2"])
    assert exc.override == "duration=-2"


def test_the_cli_names_the_override_not_the_installed_file(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path / "o"), "--set", "duration=1e12"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: --set duration=1e12: {LONGEST_RUN}") and err.count("\n") == 1
    assert "fig07_exponential.toml" not in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["paper/fig07_exponential", "fig05_constant", str(PAPER / "fig07_exponential.toml")])
def test_the_python_api_takes_experiment_names_as_the_cli_does(name):
    cfg = load_config(name, ["controller.dt=0.1"])
    assert cfg.controller.dt == 0.1 and cfg.plant.type == "kinematic"


def test_an_ambiguous_stem_lists_the_names():
    exc = error("fig07_exponential")
    assert "ambiguous" in exc.problem and "paper/fig07_exponential" in exc.problem


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("paper/fig7", "no such file or experiment name; close experiment names: paper/fig07_exponential, "),
        ("fig07_exponentail", "no such file or experiment name; close experiment names: paper/fig07_exponential"),
        ("experiments/paper/fig07_exponential.toml", "file not found; the shipped experiment is loaded by name: "),
        ("nothing_like_it", "no such file or experiment name ('nlmpc-mj list' lists them all)"),
    ],
)
def test_an_unknown_name_lists_close_names(name, problem, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the checkout: its experiments/ is not found relative to here
    exc = error(name)
    assert exc.source == name and exc.problem.startswith(problem)


def test_the_cli_and_the_api_give_the_same_unknown_name_error(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "paper/fig7"]) == 2
    assert capsys.readouterr().err == f"error: {error('paper/fig7').one_line()}\n"


def _keys(table, prefix=""):
    for k, v in table.items():
        yield prefix + k
        if isinstance(v, dict):
            yield from _keys(v, f"{prefix}{k}.")


def test_random_overrides_of_valid_experiments_are_blamed_on_an_override_and_never_crash():
    """The shipped files are valid: whatever a few random overrides break, the error names one of them, as one
    line, and nothing but ConfigError is raised."""
    from nlmpc_mj.config.load import config_to_dict

    files = [
        "mujoco/fig07_feasible",
        "paper/fig10_tracking_nonlinear",
        "paper/fig03_samson",
        "paper/fig08_terminal_constraint",
    ]
    keys = sorted({k for f in files for k in _keys(config_to_dict(load_config(f)))})
    keys += ["plant.mismatch.push.time", "plant.mismatch.push.force", "reference.radius", "reference.u_r"]
    values = ["-1", "0", "1e12", "1e-12", "nan", "inf", "true", '"robot"', '"measured"', "[]", "[1, 2]", "[1, 2, 3]"]
    values += [
        "{}",
        "{time=-1}",
        '"x"',
        "0.003",
        "1e400",
        "[nan, 1]",
        '"circle"',
        '"mujoco"',
        '"samson"',
        "2.5",
        "1000",
    ]
    rng = random.Random(0)
    failed = 0
    for _ in range(1200):
        overrides = [f"{rng.choice(keys)}={rng.choice(values)}" for _ in range(rng.randint(1, 3))]
        try:
            load_config(rng.choice(files), overrides)
        except ConfigError as exc:
            failed += 1
            assert exc.override in overrides and exc.source == "--set", (overrides, exc.one_line())
            assert "\n" not in exc.one_line()
    assert failed > 800  # most random values are wrong somewhere
