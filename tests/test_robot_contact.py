"""robot.py's floor check: a robot whose wheels or castor do not touch the floor at rest is a one-line config error
naming the file, the geom and the gap; the shipped robots rest on all three; the check places the robot as the
MuJoCo plant does."""

import re

import mujoco
import pytest

from nlmpc_mj import load_config, robot
from nlmpc_mj.cli import main
from nlmpc_mj.errors import ConfigError

RADIUS = 0.04
"""The small robot's wheel radius [m]; its chassis frame rests at this height."""
CASTOR_RADIUS = 0.01


def small_robot(tmp_path, castor_raise=0.0, wheel_raise=0.0, castor_collides=True, name="small.xml"):
    """A two-wheel robot written with MjSpec, following the naming convention: the castor's lowest point raised
    by ``castor_raise`` [m] above the floor at rest (negative: sunk into it), the wheels' axle by
    ``wheel_raise`` [m] above the chassis frame."""
    spec = mujoco.MjSpec()
    spec.modelname = "small"
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    chassis = spec.worldbody.add_body(name="chassis", pos=[0, 0, RADIUS], mass=1.0, ipos=[-0.03, 0, 0])
    chassis.inertia, chassis.explicitinertial = [0.004, 0.004, 0.006], True
    chassis.add_freejoint()
    chassis.add_geom(
        name="castor_collision",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[CASTOR_RADIUS, 0, 0],
        pos=[-0.1, 0, CASTOR_RADIUS - RADIUS + castor_raise],
        condim=1,
        contype=int(castor_collides),
        conaffinity=int(castor_collides),
    )
    for side, y in (("left", 0.1), ("right", -0.1)):
        wheel = chassis.add_body(name=f"{side}_wheel", pos=[0, y, wheel_raise], mass=0.1, ipos=[0, 0, 0])
        wheel.inertia, wheel.explicitinertial = [4e-5, 8e-5, 4e-5], True
        wheel.add_joint(name=f"{side}_wheel", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
        wheel.add_geom(name=f"{side}_wheel_collision", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[RADIUS, 0, 0], mass=0)
        act = spec.add_actuator(name=f"{side}_wheel", target=f"{side}_wheel", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_velocity(kv=0.1)
        act.ctrllimited, act.ctrlrange = mujoco.mjtLimited.mjLIMITED_TRUE, [-50, 50]
        act.forcelimited, act.forcerange = mujoco.mjtLimited.mjLIMITED_TRUE, [-0.1, 0.1]
    spec.compile()
    path = tmp_path / name
    path.write_text(spec.to_xml())
    return path


def rejection(path) -> str:
    with pytest.raises(ConfigError) as info:
        load_config("x.toml", [f"plant.robot='{path}'"], text="")
    assert info.value.key == "plant.robot"
    return info.value.problem


def gap_mm(problem: str) -> float:
    return float(re.search(r"(-?[0-9.]+) mm (above|into)", problem)[1])


def test_a_castor_2_cm_above_the_floor_is_rejected_with_its_gap(tmp_path):
    path = small_robot(tmp_path, castor_raise=0.02)
    problem = rejection(path)
    assert str(path) in problem and "'castor_collision'" in problem and "above the floor" in problem
    assert gap_mm(problem) == pytest.approx(20.0, abs=0.05)


def test_a_raised_wheel_is_rejected_with_its_gap(tmp_path):
    problem = rejection(small_robot(tmp_path, wheel_raise=0.015))
    assert "'left_wheel_collision'" in problem and "above the floor" in problem
    assert gap_mm(problem) == pytest.approx(15.0, abs=0.05)


def test_a_castor_sunk_into_the_floor_is_rejected(tmp_path):
    problem = rejection(small_robot(tmp_path, castor_raise=-0.005))
    assert "'castor_collision'" in problem and "sunk" in problem
    assert gap_mm(problem) == pytest.approx(5.0, abs=0.05)


def test_a_castor_that_cannot_collide_with_the_floor_is_rejected(tmp_path):
    problem = rejection(small_robot(tmp_path, castor_collides=False))
    assert "'castor_collision'" in problem and "never touches the floor" in problem


def test_a_gap_within_the_tolerance_is_accepted_and_measured(tmp_path):
    """0.5 mm, half the tolerance: described, and the measured clearance is the raise."""
    path = small_robot(tmp_path, castor_raise=0.5e-3)
    assert robot.describe(path).castor_offset == pytest.approx(0.1)
    clearances = robot.floor_clearances(path)
    assert clearances["castor_collision"] == pytest.approx(0.5e-3, abs=1e-9)
    assert clearances["left_wheel_collision"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("name", list(robot.shipped_robots()))
def test_the_shipped_robots_rest_on_both_wheels_and_the_castor(name):
    clearances = robot.floor_clearances(robot.robot_file(name))
    assert set(clearances) == {"left_wheel_collision", "right_wheel_collision", "castor_collision"}
    assert max(abs(g) for g in clearances.values()) < 1e-6


def test_the_check_places_the_robot_as_the_plant_starts_it(tmp_path):
    """The clearances the check measures equal the distances of the plant's own first state to its floor."""
    from nlmpc_mj.plants import make_plant

    path = small_robot(tmp_path, castor_raise=0.7e-3)
    text = 'initial_state = [0.3, -0.2, 2.0]\n[plant]\ntype = "mujoco"\n'
    cfg = load_config("r.toml", [f"plant.robot='{path}'"], text=text)
    plant = make_plant(cfg)
    floor = plant.model.geom("floor").id
    for name, gap in robot.floor_clearances(path).items():
        measured = mujoco.mj_geomDistance(plant.model, plant.data, plant.model.geom(name).id, floor, 1.0, None)
        assert gap == pytest.approx(measured, abs=1e-9)
    assert robot.floor_clearances(path)["castor_collision"] == pytest.approx(0.7e-3, abs=1e-9)


def test_the_cli_gives_one_line_and_exit_2(tmp_path, capsys):
    path = small_robot(tmp_path, castor_raise=0.02)
    config = tmp_path / "exp.toml"
    config.write_text(f'[plant]\ntype = "mujoco"\nrobot = "{path.name}"\n')
    assert main(["run", str(config), "--out", str(tmp_path / "out"), "--no-rrd"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and err.startswith(f"error: {config}: plant.robot: robot file {path}: ")
    assert not (tmp_path / "out").exists()
