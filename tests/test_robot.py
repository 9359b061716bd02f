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


def test_inertias_friction_and_gravity_equal_the_nominal_parameters(model):
    chassis, left, right = (model.body(n) for n in ("chassis", "left_wheel", "right_wheel"))
    np.testing.assert_allclose(chassis.inertia, robot.CHASSIS_INERTIA)
    np.testing.assert_allclose(left.inertia, robot.WHEEL_INERTIA)
    np.testing.assert_allclose(right.inertia, robot.WHEEL_INERTIA)
    for name in ("left_wheel", "right_wheel"):
        joint = model.joint(name)
        assert model.dof_armature[joint.dofadr[0]] == pytest.approx(robot.WHEEL_ARMATURE)
        assert model.dof_damping[joint.dofadr[0]] == pytest.approx(robot.WHEEL_DAMPING)
        assert model.geom(f"{name}_collision").friction[0] == pytest.approx(robot.FRICTION)
    assert model.geom("castor_collision").condim[0] == 1  # frictionless
    assert model.geom("castor_collision").pos[0] == pytest.approx(-robot.CASTOR_OFFSET)
    assert np.linalg.norm(model.opt.gravity) == pytest.approx(robot.GRAVITY)


def _rest(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    for _ in range(500):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    return data


def test_derived_limits_equal_values_computed_from_the_compiled_model(model):
    """robot.limits() from the constants, against MuJoCo's own mass matrix, contact forces and limits."""
    limits = robot.limits()
    data = _rest(model)
    chassis = model.body("chassis").id
    r = model.geom("left_wheel_collision").size[0]
    b = abs(model.body("left_wheel").pos[1] - model.body("right_wheel").pos[1])
    dofs = [model.joint(f"{s}_wheel").dofadr[0] for s in ("left", "right")]
    # Effective mass and yaw inertia: the kinetic energy of a unit forward speed and a unit yaw rate
    # about the axle midpoint (the chassis frame's origin), wheels rolling, from MuJoCo's mass matrix.
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    R = data.xmat[chassis].reshape(3, 3)
    forward, yaw = np.zeros(model.nv), np.zeros(model.nv)
    forward[:3] = R[:, 0]
    forward[dofs] = 1 / r
    yaw[5] = 1.0  # the free joint's angular velocity is in the body frame
    yaw[dofs] = -b / (2 * r), b / (2 * r)
    assert forward @ M @ forward == pytest.approx(limits.forward_mass, rel=1e-6)
    assert yaw @ M @ yaw == pytest.approx(limits.yaw_inertia, rel=1e-6)
    assert model.body_subtreemass[chassis] == pytest.approx(limits.mass)
    # The wheels' share of the weight: normal forces of the wheel contacts at rest.
    normal = {}
    for i in range(data.ncon):
        force = np.zeros(6)
        mujoco.mj_contactForce(model, data, i, force)
        normal[model.geom(data.contact[i].geom2).name] = force[0]
    weight = model.body_subtreemass[chassis] * np.linalg.norm(model.opt.gravity)
    wheels = normal["left_wheel_collision"] + normal["right_wheel_collision"]
    assert wheels / weight == pytest.approx(limits.wheel_load_share, rel=1e-3)
    assert normal["castor_collision"] / weight == pytest.approx(1 - limits.wheel_load_share, rel=1e-3)
    # Accelerations from MuJoCo's torque limit and friction; time constants from its gain.
    tau = model.actuator_forcerange[model.actuator("left_wheel").id, 1]
    mu = model.geom("left_wheel_collision").friction[0]
    kv = model.actuator("left_wheel").gainprm[0]
    assert 2 * tau / (r * forward @ M @ forward) == pytest.approx(limits.forward_accel_torque, rel=1e-6)
    assert tau * b / (r * yaw @ M @ yaw) == pytest.approx(limits.yaw_accel_torque, rel=1e-6)
    assert forward @ M @ forward * r**2 / (2 * kv) == pytest.approx(limits.forward_time_constant, rel=1e-6)
    assert 2 * yaw @ M @ yaw * r**2 / (kv * b**2) == pytest.approx(limits.yaw_time_constant, rel=1e-6)
    # Grip without load transfer bounds the grip-limited accelerations from above.
    assert limits.forward_accel_grip < mu * np.linalg.norm(model.opt.gravity) * wheels / weight
    # The centre-of-mass height the load transfers use: the subtree's, at rest.
    assert data.subtree_com[chassis][2] == pytest.approx(robot.NOMINAL.com_height, abs=1e-4)
