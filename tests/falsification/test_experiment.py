"""A point written back as an experiment file: loading it gives the point's config, for every controller of the
shipped Monte Carlo (MuJoCo, estimators, resolved "robot" bounds, unset mismatch keys)."""

import dataclasses
import tomllib

import pytest
from paths import ROBUSTNESS

from nlmpc_mj.config.load import load_config
from nlmpc_mj.falsification import search_space
from nlmpc_mj.falsification.evaluate import point_config
from nlmpc_mj.falsification.experiment import experiment_toml
from nlmpc_mj.robustness.spec import load_sweep


@pytest.fixture(scope="module")
def montecarlo():
    return load_sweep(ROBUSTNESS / "montecarlo.toml")


def test_every_controller_of_the_montecarlo_round_trips(montecarlo, tmp_path):
    space = search_space(montecarlo)
    for controller in montecarlo.controllers:
        config = point_config(montecarlo, controller, space.values([0.3] * space.size))
        path = tmp_path / f"{controller}.toml"
        path.write_text(experiment_toml(config, controller, "a point", "header line\nsecond"))
        loaded = load_config(path)
        assert loaded == dataclasses.replace(config, name=controller, description="a point"), controller


def test_unset_values_are_left_out_and_the_header_is_comments(montecarlo):
    config = point_config(montecarlo, "samson", {})
    text = experiment_toml(config, "n", "d", "one\ntwo")
    assert text.startswith("# one\n# two\n")
    data = tomllib.loads(text)
    assert "wheel_friction" not in data["plant"]["mismatch"]  # None: the robot's own
    assert data["plant"]["type"] == "mujoco" and data["name"] == "n"
