"""The search box: ranges from [search] or [montecarlo.keys], nominal values, the unit-box map, and bad input."""

import dataclasses
import math

import numpy as np
import pytest
from falsify_problems import HIGH, LOW, NOMINAL, SWEEP, write_problem
from paths import ROBUSTNESS

from nlmpc_mj.errors import ConfigError
from nlmpc_mj.falsification.space import search_space
from nlmpc_mj.robustness.spec import load_sweep


def space_of(tmp_path, search: str, text: str = SWEEP):
    """The box of the still problem with its [search] table replaced by ``search``."""
    return search_space(load_sweep(write_problem(tmp_path, text.split("[search]")[0] + search)))


def test_a_list_key_is_one_dimension_per_component_with_the_base_as_nominal(still):
    space = search_space(still)
    assert [d.name for d in space.dimensions] == ["initial_state[0]", "initial_state[1]", "initial_state[2]"]
    assert [(d.low, d.high, d.nominal) for d in space.dimensions] == list(zip(LOW, HIGH, NOMINAL, strict=True))
    assert space.nominal == pytest.approx([0.25, 0.75, 4.0 / 6.0])
    assert space.values([0.5, 0.25, 1.0]) == {"initial_state": [0.0, -0.5, 3.0]}
    assert space.unit({"initial_state": [0.0, -0.5, 3.0]}) == pytest.approx([0.5, 0.25, 1.0])
    # distances in range units: 0.4 m in x over a 2 m range is 0.2
    assert space.distance(space.unit({"initial_state": [-0.1, 0.5, 1.0]})) == pytest.approx(0.2)
    assert space.offsets(space.unit({"initial_state": [-0.5, 0.2, 1.6]})) == pytest.approx(
        {"initial_state[0]": 0.0, "initial_state[1]": -0.15, "initial_state[2]": 0.1}
    )


def test_a_scalar_key_and_a_given_nominal(tmp_path):
    space = space_of(
        tmp_path,
        '[search]\n"plant.mismatch.measurement_delay" = { low = 0.0, high = 0.1 }\n'
        '"controller.weight_growth" = { low = 1.0, high = 3.0, nominal = 1.5 }\n',
    )
    delay, growth = space.dimensions
    assert (delay.name, delay.index, delay.nominal, delay.nominal_source) == (
        "plant.mismatch.measurement_delay",
        None,
        0.0,
        "base",
    )
    assert (growth.nominal, growth.nominal_source) == (1.5, "search")
    assert space.values([0.5, 0.25]) == {"plant.mismatch.measurement_delay": 0.05, "controller.weight_growth": 1.5}


def test_a_montecarlo_table_is_the_box_normals_at_a_stated_number_of_std(tmp_path):
    """The shipped Monte Carlo's keys: uniforms as given; a normal's mean +- 3 std (default) or normal_std;
    wheel_friction and wheel_torque_limit, unset in the base, have the robot's own values (its MJCF's wheel
    geom friction and actuator force range, read here from the compiled model, another path)."""
    sweep = load_sweep(ROBUSTNESS / "montecarlo.toml")
    space = search_space(sweep)
    by_name = {d.name: d for d in space.dimensions}
    assert space.origin == "montecarlo" and space.normal_std == 3.0
    assert (by_name["plant.mismatch.com_offset[1]"].low, by_name["plant.mismatch.com_offset[1]"].high) == (
        pytest.approx(-0.015),
        pytest.approx(0.015),
    )
    assert (by_name["plant.mismatch.floor_slope"].low, by_name["plant.mismatch.floor_slope"].high) == (-6.0, 6.0)
    import mujoco

    from nlmpc_mj.robot import robot_file

    model = mujoco.MjModel.from_xml_path(str(robot_file(sweep.config.plant.robot)))
    friction = by_name["plant.mismatch.wheel_friction[0]"]
    assert (friction.low, friction.high, friction.nominal_source) == (0.6, 1.2, "robot")
    assert friction.nominal == pytest.approx(model.geom("left_wheel_collision").friction[0])
    torque = by_name["plant.mismatch.wheel_torque_limit"]
    assert torque.nominal == pytest.approx(model.actuator("left_wheel").forcerange[1])
    assert by_name["plant.mismatch.track_width_scale"].nominal == 1.0
    assert space.size == 1 + 1 + 1 + 1 + 1 + 1 + 2 + 3 + 1 + 3 + 1 + 1
    wider = search_space(dataclasses.replace(sweep, search={"normal_std": 2}))
    assert {d.name: d.high for d in wider.dimensions}["plant.mismatch.floor_slope"] == 4.0


@pytest.mark.parametrize(
    ("search", "key", "problem"),
    [
        ('"initial_state" = { low = [0.0, 0.0, 0.0], high = [1.0, 0.0, 1.0] }', "search.initial_state", "empty"),
        ('"plant.mismatch.measurement_delay" = { low = 0.1, high = 0.0 }', "search.plant.mismatch", "inverted"),
        ('"plant.mismatch.nonsense" = { low = 0.0, high = 1.0 }', "search.plant.mismatch.nonsense", "unknown"),
        ('"plant.mismatch.measurement_delay" = { low = -0.1, high = 0.1 }', "search.plant.mismatch", "at -0.1"),
        ('"initial_state" = { low = [0.0, 0.0], high = [1.0, 1.0] }', "search.initial_state", "3"),
        ('"controller.prediction_horizon" = { low = 5.0, high = 20.0 }', "search.controller", "integer"),
        ('"initial_state" = { low = 0.0 }', "search.initial_state", "high"),
        ('"initial_state" = { low = "a", high = 1.0 }', "search.initial_state.low", "number"),
        ('"seed" = { low = 0.0, high = 9.0 }', "search.seed", "seeds"),
        ("normal_std = -1", "search.normal_std", ""),
    ],
)
def test_bad_ranges_are_config_errors_naming_the_key(tmp_path, search, key, problem):
    with pytest.raises(ConfigError) as caught:
        space_of(tmp_path, "[search]\n" + search + "\n")
    message = str(caught.value)
    assert message.startswith(str(tmp_path / "still.toml")) and f": {key}" in message
    assert problem in message and "\n" not in message


def test_a_sweep_without_ranges_or_draws_has_nothing_to_search(tmp_path):
    text = SWEEP.split("[search]")[0] + '[grid]\n"plant.mismatch.measurement_delay" = [0.0]\n'
    with pytest.raises(ConfigError, match="search: nothing to search"):
        search_space(load_sweep(write_problem(tmp_path, text)))


def test_a_key_set_by_a_controller_cannot_also_be_searched(tmp_path):
    text = SWEEP.replace(
        'still = { "controller.type" = "still:Still" }',
        'still = { "controller.type" = "still:Still", "plant.mismatch.measurement_delay" = 0.01 }',
    )
    with pytest.raises(ConfigError, match=r"controllers\.still\.plant\.mismatch\.measurement_delay: is also searched"):
        space_of(tmp_path, '[search]\n"plant.mismatch.measurement_delay" = { low = 0.0, high = 0.1 }\n', text)


def test_linked_keys_set_both_and_take_the_first_as_nominal(tmp_path):
    space = space_of(
        tmp_path,
        '[search]\n"plant.mismatch.wheel_radius_left_scale+plant.mismatch.wheel_radius_right_scale" = '
        "{ low = 0.9, high = 1.1 }\n",
    )
    (d,) = space.dimensions
    assert d.nominal == 1.0 and math.isclose(space.values(np.array([0.75]))[d.key], 1.05)


def test_a_key_that_one_controller_lacks_is_bad_input_naming_that_controller(tmp_path):
    """An NLMPC weight searched for an NLMPC and a feedback law: the feedback law's configs cannot have it."""
    path = tmp_path / "mixed.toml"
    path.write_text(
        'base = "paper/fig07_exponential"\nset = { duration = 1.0 }\n[controllers]\nn = {}\n'
        's = { "controller.type" = "samson" }\n[search]\n"controller.weight_growth" = { low = 1.5, high = 2.5 }\n'
    )
    with pytest.raises(ConfigError) as info:
        search_space(load_sweep(path))
    assert info.value.key == "search.controller.weight_growth"
    assert info.value.problem.startswith("for controller 's': at 1.5: ")
