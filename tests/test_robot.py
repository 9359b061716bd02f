"""The MJCF robot: the compiled model equals the nominal parameters, and it loads, rests and steps cleanly."""

import mujoco
import numpy as np
import pytest

from nlmpc_mj import robot


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(robot.SCENE))


def warnings(data):
    return {
        mujoco.mjtWarning(i).name: int(data.warning[i].number)
        for i in range(len(data.warning))
        if data.warning[i].number
    }


def test_geometry_equals_the_nominal_parameters(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    left, right = (model.geom(f"{s}_wheel_collision") for s in ("left", "right"))
    assert left.size[0] == pytest.approx(robot.WHEEL_RADIUS)
    assert right.size[0] == pytest.approx(robot.WHEEL_RADIUS)
    centres = data.xpos[[model.body("left_wheel").id, model.body("right_wheel").id]]
    assert np.linalg.norm(centres[0] - centres[1]) == pytest.approx(robot.TRACK_WIDTH)
    assert model.body("chassis").mass[0] == pytest.approx(robot.CHASSIS_MASS)
    assert model.body("left_wheel").mass[0] == pytest.approx(robot.WHEEL_MASS)
    assert model.body("chassis").ipos[0] == pytest.approx(robot.COM_OFFSET)


def test_actuators_equal_the_nominal_parameters(model):
    for name in ("left_wheel", "right_wheel"):
        act = model.actuator(name)
        assert act.gainprm[0] == pytest.approx(robot.WHEEL_KV)
        np.testing.assert_allclose(act.forcerange, [-robot.WHEEL_TORQUE_LIMIT, robot.WHEEL_TORQUE_LIMIT])
        np.testing.assert_allclose(act.ctrlrange, [-robot.WHEEL_SPEED_LIMIT, robot.WHEEL_SPEED_LIMIT])
    # The paper's extreme input, |u| = 2 with |w| = 3, is inside the wheel-speed range.
    assert max(abs(v) for v in robot.wheel_speeds(2.0, 3.0)) < robot.WHEEL_SPEED_LIMIT


def test_centre_of_mass_inside_the_support_triangle(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    com = data.subtree_com[model.body("chassis").id][:2]
    half = robot.TRACK_WIDTH / 2
    # Triangle (0, +half), (0, -half), (-castor, 0): x in (-castor, 0), |y| < half (1 + x / castor).
    assert -robot.CASTOR_OFFSET < com[0] < 0
    assert abs(com[1]) < half * (1 + com[0] / robot.CASTOR_OFFSET)


def test_rests_with_zero_control_and_no_warnings(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    for _ in range(500):
        mujoco.mj_step(model, data)
    start = data.qpos[:3].copy()
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.qpos[:3] - start) < 1e-6
    assert warnings(data) == {}


def test_steps_under_random_controls_without_warnings(model):
    """The menagerie test: 2 s of random in-range controls, no warnings."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    for i in range(int(2.0 / model.opt.timestep)):
        if i % 50 == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    assert warnings(data) == {}
    assert np.all(np.isfinite(data.qpos))


def test_closed_loop_fig07_in_mujoco_reaches_the_origin(paper_config):
    """Issue 3's nominal closed-loop check: within 0.02 m and 0.05 rad of the origin after 10 s."""
    from nlmpc_mj import run_experiment

    r = run_experiment(paper_config("fig07_exponential", 'plant.type="mujoco"'))
    assert r.metrics["status"] == "completed"
    assert r.metrics["final_position_error"] < 0.02
    assert r.metrics["final_heading_error"] < 0.05
    assert r.metrics["physics_warnings"] == {}
