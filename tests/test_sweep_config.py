"""Sweep files: trials, seeds and draws are deterministic; bad sweeps fail before any trial runs."""

import subprocess
import sys

import numpy as np
import pytest

from nlmpc_mj import ConfigError
from nlmpc_mj.sweep_config import load_sweep, trials

SWEEP = """
name = "s"
base = "paper/fig07_exponential"
seed = 7
set = { duration = 2.0 }
[controllers]
a = {}
b = { "controller.weight_growth" = 1.0 }
[grid]
"plant.mismatch.sensor_noise_std" = [[0.0, 0.0, 0.0], [0.01, 0.01, 0.02]]
[montecarlo]
trials = 3
[montecarlo.keys]
"plant.mismatch.measurement_delay" = { dist = "uniform", low = 0.0, high = 0.05 }
"plant.mismatch.sensor_noise_std" = { dist = "normal", mean = [0.01, 0.01, 0.01], std = [0.001, 0.001, 0.001] }
"""


def write(tmp_path, text):
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return path


def test_trials_cover_controllers_grid_and_draws(tmp_path):
    sweep = load_sweep(write(tmp_path, SWEEP))
    ts = trials(sweep)
    assert len(ts) == 2 * 2 + 3 * 2
    assert [t.index for t in ts] == list(range(10))
    assert len({t.seed for t in ts}) == 10
    mc = [t for t in ts if t.level == "montecarlo"]
    # each draw is shared by both controllers (paired comparison), and within its range
    assert mc[0].params == mc[1].params and mc[0].params != mc[2].params
    assert all(0.0 <= t.params["plant.mismatch.measurement_delay"] <= 0.05 for t in mc)
    assert ts[0].overrides(sweep)[0] == "duration=2.0"


def test_trials_are_the_same_every_time_and_seeds_depend_only_on_index(tmp_path):
    a = trials(load_sweep(write(tmp_path, SWEEP)))
    b = trials(load_sweep(write(tmp_path, SWEEP)))
    assert a == b
    other = trials(load_sweep(write(tmp_path, SWEEP.replace("seed = 7", "seed = 8"))))
    assert [t.seed for t in other] != [t.seed for t in a]
    expected = int(np.random.SeedSequence(7, spawn_key=(0, 3)).generate_state(1)[0])
    assert a[3].seed == expected


def test_linked_keys_set_both(tmp_path):
    text = SWEEP.replace(
        '"plant.mismatch.sensor_noise_std" = [[0.0, 0.0, 0.0], [0.01, 0.01, 0.02]]',
        '"plant.mismatch.measurement_delay+plant.mismatch.computation_delay" = [0.02]',
    )
    t = trials(load_sweep(write(tmp_path, text)))[0]
    assert t.params == {"plant.mismatch.measurement_delay": 0.02, "plant.mismatch.computation_delay": 0.02}


@pytest.mark.parametrize(
    ("old", "new", "key", "fragment"),
    [
        ('name = "s"', 'name = "s"\nbogus = 1', "bogus", "unknown key"),
        (
            '"plant.mismatch.sensor_noise_std" = [[',
            '"plant.mismatch.no_such_key" = [1.0]\n"x.y" = [[',
            "grid.plant.mismatch.no_such_key",
            "unknown key",
        ),
        ("[[0.0, 0.0, 0.0], [0.01, 0.01, 0.02]]", "[]", "grid.plant.mismatch.sensor_noise_std", "non-empty list"),
        (
            "low = 0.0, high = 0.05",
            "low = 0.05, high = 0.0",
            "montecarlo.keys.plant.mismatch.measurement_delay",
            "low must be below",
        ),
        (
            "std = [0.001, 0.001, 0.001]",
            "std = [0.001, 0.0, 0.001]",
            "montecarlo.keys.plant.mismatch.sensor_noise_std",
            "std must be > 0",
        ),
        (
            'dist = "uniform"',
            'dist = "cauchy"',
            "montecarlo.keys.plant.mismatch.measurement_delay.dist",
            "expected one of",
        ),
        ("trials = 3", "trials = -1", "montecarlo.trials", "integer >= 0"),
        (
            'b = { "controller.weight_growth" = 1.0 }',
            'b = { "controller.weight_growth" = -1.0 }',
            "controllers.b",
            "must be > 0",
        ),
        ('base = "paper/fig07_exponential"', 'base = "nowhere.toml"', "", "file not found"),
        (
            "low = 0.0, high = 0.05",
            'low = "abc", high = 0.05',
            "montecarlo.keys.plant.mismatch.measurement_delay",
            "must be numbers",
        ),
        (
            "mean = [0.01, 0.01, 0.01], std = [0.001, 0.001, 0.001]",
            "mean = [0.0, 0.0, 0.0], std = [0.01, 0.01, 0.01]",
            "montecarlo.keys.plant.mismatch.sensor_noise_std",
            "draws an invalid value",
        ),
        (
            'b = { "controller.weight_growth" = 1.0 }',
            'b = { "plant.mismatch.measurement_delay" = 0.01 }',
            "controllers.b.plant.mismatch.measurement_delay",
            "is also swept",
        ),
        ("set = { duration = 2.0 }", "set = { duration = 2.0, seed = 3 }", "set.seed", "derived per trial"),
    ],
)
def test_bad_sweeps_name_the_key(tmp_path, old, new, key, fragment):
    assert old in SWEEP
    with pytest.raises(ConfigError) as info:
        load_sweep(write(tmp_path, SWEEP.replace(old, new)))
    assert fragment in info.value.one_line()
    if key:
        assert info.value.key == key or info.value.key.startswith(key)


def test_empty_sweep_is_rejected(tmp_path):
    with pytest.raises(ConfigError, match="needs a non-empty"):
        load_sweep(write(tmp_path, 'base = "paper/fig07_exponential"\n'))


def test_cli_rejects_a_bad_sweep_before_any_trial(tmp_path):
    bad = write(tmp_path, SWEEP.replace("low = 0.0, high = 0.05", "low = 0.05, high = 0.0"))
    proc = subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", "sweep", str(bad), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"error: {bad}: montecarlo.keys.plant.mismatch.measurement_delay: ")
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()
