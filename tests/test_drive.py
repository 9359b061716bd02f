"""The differential drive: the input map and the arcs against the wheels' kinematics and the exact unicycle."""

import ast
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from nlmpc_mj import drive, unicycle
from nlmpc_mj.drive import ARC_SCALAR, ARC_SERIES_BELOW, arc_motion, dead_reckon, input_map, wheel_increments

R, B = 0.035, 0.15


def test_the_input_map_is_what_scaled_wheels_do():
    """A command through nominal wheels, rolled by wheels of the true radii and track: the map's (u, w)."""
    scales = np.array([0.95, 1.1, 1.2])
    command = np.array([0.5, 1.5])
    left, right = wheel_increments(command[None], R, B, 1.0)[0]
    u = 0.5 * R * (scales[0] * left + scales[1] * right)
    w = R * (scales[1] * right - scales[0] * left) / (B * scales[2])
    assert input_map(scales, B) @ command == pytest.approx([u, w], rel=1e-12)
    assert input_map(np.ones(3), B) == pytest.approx(np.eye(2))
    assert arc_motion(left, right, scales, R, B) == pytest.approx((u, w), rel=1e-12)


def test_nominal_wheels_turn_a_command_back_into_itself():
    """wL = (u - b w / 2) / r and wR = (u + b w / 2) / r, rolled by nominal wheels: (u, w) again."""
    command = np.array([[0.4, -2.0], [-0.2, 0.0], [0.0, 3.0]])
    inc = wheel_increments(command, R, B, 0.5)
    assert inc[0] == pytest.approx([(0.4 + 0.075 * 2.0) * 0.5 / R, (0.4 - 0.075 * 2.0) * 0.5 / R], rel=1e-12)
    for (left, right), (u, w) in zip(inc, command, strict=True):
        assert arc_motion(left, right, drive.NOMINAL_SCALES, R, B) == pytest.approx((0.5 * u, 0.5 * w), abs=1e-15)


def test_an_arc_is_the_unicycle_held_at_its_wheel_speeds():
    """Wheels turning at constant speeds for 0.7 s, taken as one arc: the exact unicycle's pose."""
    scales = np.array([1.05, 0.97, 1.1])
    command = np.array([0.6, 2.5])
    left, right = wheel_increments(command[None], R, B, 0.7)[0]
    achieved = input_map(scales, B) @ command
    expected = unicycle.exact_step(np.array([0.2, -0.1, 0.4]), achieved, 0.7)
    assert dead_reckon(ARC_SCALAR, (0.2, -0.1, 0.4), [(left, right)], scales, R, B) == pytest.approx(
        tuple(expected), abs=1e-12
    )


def test_the_odometry_and_the_arcs_are_one_definition():
    """odometry.integrate's pose is dead_reckon's in floats, to the bit, turns from zero to over a radian."""
    from nlmpc_mj.estimation.odometry import integrate

    rng = np.random.default_rng(3)
    sums = rng.normal(3.0, 2.0, (6, 2))
    sums[0] = [1.0, 1.0]
    sums[1] = [1.0, 1.0 + 1e-6]
    scales = np.array([1.02, 0.97, 1.1])
    for derivatives in (False, True):
        pose = integrate(np.array([0.1, 0.2, 0.3]), sums, scales, R, B, derivatives=derivatives).pose
        assert tuple(pose) == dead_reckon(ARC_SCALAR, (0.1, 0.2, 0.3), sums.tolist(), scales, R, B)


@pytest.mark.parametrize("a", [0.0, 1e-9, -1e-4, 0.01, -0.0499, 0.0501, 0.3, -1.2])
def test_the_arcs_sinc_is_sin_a_over_a_on_both_sides_of_its_series(a):
    expected = 1.0 if a == 0.0 else math.sin(a) / a
    assert ARC_SCALAR.sinc(a) == pytest.approx(expected, abs=3.2e-12)


def test_the_arcs_series_error_is_its_next_term_at_the_switch():
    """The series' error at a = 0.05 is about the first omitted term, a^6 / 5040 = 3.1e-12."""
    error = drive.arc_sinc_series(ARC_SERIES_BELOW) - math.sin(0.05) / 0.05
    assert error == pytest.approx(0.05**6 / 5040, rel=1e-3)


def imported(module: str) -> set[str]:
    """The modules a module of the package imports, read from its source (importing it imports the package)."""
    path = Path(importlib.util.find_spec(module).origin)
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("module", ["nlmpc_mj.plants.kinematic", "nlmpc_mj.drive", "nlmpc_mj.unicycle"])
def test_the_plant_and_the_model_import_neither_the_estimator_nor_casadi(module):
    """The kinematic plant takes the robot's kinematics from the neutral modules, which the estimator and the
    controllers use too (docs/layout.md)."""
    names = imported(module)
    assert "nlmpc_mj.drive" in imported("nlmpc_mj.plants.kinematic")
    assert not [
        n for n in names if n.split(".")[0] == "casadi" or n.startswith(("nlmpc_mj.estimation", "nlmpc_mj.controllers"))
    ]
