"""The plant's MuJoCo model: built from the scene file (without its skybox), parsed once, and physical
mismatches with their physical effect: castor friction, the centre of mass's load split, inertia scaling."""

import numpy as np
import pytest
from paths import MUJOCO

from nlmpc_mj import load_config, robot, run_experiment

NOMINAL = robot.describe()
FLOOR = "floor"
"""The floor geom's name in the plant's model (mjcf/floor.xml's)."""
"""The default robot's nominal parameters, read from its MJCF."""


def model_fields(model):
    """Every numeric field of a compiled model (arrays, sizes, options, statistics), by name."""
    fields = {}
    for owner, prefix in ((model, ""), (model.opt, "opt."), (model.stat, "stat.")):
        for name in dir(owner):
            value = getattr(owner, name) if not name.startswith("_") else None
            if isinstance(value, np.ndarray | int | float) and not isinstance(value, bool):
                fields[prefix + name] = np.array(value)
    return fields


def differing(a, b):
    fa, fb = model_fields(a), model_fields(b)
    assert fa.keys() == fb.keys()
    return {k for k in fa if fa[k].shape != fb[k].shape or not np.array_equal(fa[k], fb[k])}


MISMATCH = {
    "wheel_radius_left_scale": 1.1,
    "wheel_radius_right_scale": 0.95,
    "track_width_scale": 0.8,
    "actuator_kv_scale": 0.3,
    "wheel_torque_limit": 0.1,
    "chassis_mass_scale": 2.0,
    "com_offset": (0.01, 0.02),
    "wheel_friction": (0.5, 0.001, 0.0001),
    "castor_friction": (0.2, 0.01, 0.0),
    "floor_slope": 4.0,
    "actuation_delay": 0.013,
}
"""Every MjSpec and mjModel mismatch at once."""
TEXTURES = {"ntex", "ntexdata", "nbuffer", "nnames", "nnames_map", "names_map", "signature", "mat_texid"}
"""Fields that follow from the skybox texture (its data, and the names and addresses after it)."""


def test_the_plant_model_is_the_scene_files_model_without_its_skybox(monkeypatch):
    """Leaving the skybox out changes only texture fields: masses, sizes, gains, options are the same."""
    import dataclasses

    import mujoco

    from nlmpc_mj.config.schema import MismatchConfig
    from nlmpc_mj.plants import model

    mismatch = dataclasses.replace(MismatchConfig(), **MISMATCH)
    plant_model = model.build_model(mismatch, 0.002)
    monkeypatch.setattr(model, "scene_spec", lambda path: mujoco.MjSpec.from_file(str(robot.SCENE)))
    file_model = model.build_model(mismatch, 0.002)
    assert file_model.ntex == plant_model.ntex + 1
    assert {k for k in differing(plant_model, file_model) if not k.startswith(("tex_", "name_"))} <= TEXTURES
    assert np.array_equal(plant_model.body_mass, file_model.body_mass)
    assert np.array_equal(plant_model.geom_size, file_model.geom_size)
    assert np.array_equal(plant_model.actuator_gainprm, file_model.actuator_gainprm)
    nominal = model.build_model(MismatchConfig(), 0.002)
    assert {"body_mass", "geom_size", "actuator_gainprm", "body_pos", "actuator_history", "opt.gravity"} <= differing(
        plant_model, nominal
    )  # the comparison sees a mismatch where there is one


def test_the_parsed_scene_is_reused_and_every_copy_compiles_to_a_freshly_parsed_model():
    import dataclasses

    from nlmpc_mj.config.schema import MismatchConfig
    from nlmpc_mj.plants import model

    mismatch = dataclasses.replace(MismatchConfig(), **MISMATCH)
    model._parsed.cache_clear()
    fresh = model.build_model(mismatch, 0.002)
    cached = model.build_model(mismatch, 0.002)
    assert model._parsed.cache_info().hits >= 1
    assert differing(fresh, cached) == set()
    assert model.build_model(MismatchConfig(), 0.002).body_mass[1] == pytest.approx(NOMINAL.chassis_mass)  # no leak


def test_an_edited_robot_file_is_parsed_again(tmp_path):
    import os
    import shutil

    from nlmpc_mj.plants.model import scene_spec

    robot_file = tmp_path / "diffdrive.xml"
    shutil.copy(robot.MJCF_DIR / "diffdrive.xml", robot_file)
    assert scene_spec(robot_file).compile().body("chassis").mass[0] == pytest.approx(1.5)
    robot_file.write_text(robot_file.read_text().replace('mass="1.5"', 'mass="2.5"'))
    stat = robot_file.stat()
    os.utime(robot_file, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))  # a new version, even within a tick
    assert scene_spec(robot_file).compile().body("chassis").mass[0] == pytest.approx(2.5)


def test_a_run_on_the_plant_model_equals_a_run_on_the_scene_files_model(monkeypatch):
    import mujoco

    from nlmpc_mj.plants import model

    overrides = [f"plant.mismatch.{k}={list(v) if isinstance(v, tuple) else v}" for k, v in MISMATCH.items()]
    cfg = load_config(MUJOCO / "fig07_exponential.toml", [*overrides, "duration=4.0"])
    cached = run_experiment(cfg)
    monkeypatch.setattr(model, "scene_spec", lambda path: mujoco.MjSpec.from_file(str(robot.SCENE)))
    from_file = run_experiment(cfg)
    timing = {"wall_time", "real_time_factor", "solve_time_ms", "time_split"}
    assert {k: v for k, v in cached.metrics.items() if k not in timing} == {
        k: v for k, v in from_file.metrics.items() if k not in timing
    }
    np.testing.assert_array_equal(cached.poses, from_file.poses)


def mujoco_plant(*overrides):
    from nlmpc_mj.plants.mujoco_plant import MujocoPlant

    return MujocoPlant(
        load_config("t.toml", ['plant.type="mujoco"', "initial_state=[0.0, 0.0, 0.0]", *overrides], text="")
    )


def castor_load(com_offset_x: float = 0.0) -> float:
    """The castor's static normal force [N] by the lever rule about the wheel contacts (robot.py's geometry):
    N_c L = M g (-x_com), with x_com the robot's centre of mass (chassis at COM_OFFSET + offset, wheels on the
    axle)."""
    mass = NOMINAL.chassis_mass + 2 * NOMINAL.wheel_mass
    x_com = NOMINAL.chassis_mass * (NOMINAL.com_offset + com_offset_x) / mass
    return mass * NOMINAL.gravity * -x_com / NOMINAL.castor_offset


def yaw_rate_in_place(*overrides) -> float:
    """Steady yaw rate [rad/s] over the last second of 3 s turning in place at a commanded 1 rad/s."""
    p = mujoco_plant(*overrides)
    p.apply(np.array([0.0, 1.0]))
    poses = p.advance(round(3.0 / p.timestep))
    last = round(1.0 / p.timestep)
    return (poses[-1, 2] - poses[-last, 2]) / ((last - 1) * p.timestep)


@pytest.mark.parametrize("integrator", ["implicitfast", "implicit", "RK4", "Euler"])
def test_plant_integrator_is_the_compiled_models_as_mjcf_spells_it(integrator):
    """plant.integrator reaches the plant's mjModel as MuJoCo's own parse of ``<option integrator=...>`` does."""
    import mujoco

    from nlmpc_mj.plants.mujoco_plant import MujocoPlant

    spelled = mujoco.MjModel.from_xml_string(f'<mujoco><option integrator="{integrator}"/></mujoco>')
    cfg = load_config(MUJOCO / "fig07_exponential.toml", [f'plant.integrator="{integrator}"'])
    assert cfg.plant.integrator == integrator
    assert MujocoPlant(cfg).model.opt.integrator == spelled.opt.integrator


def test_the_default_integrator_is_the_shipped_robots_own():
    """Without plant.integrator the plant steps with the integrator each shipped MJCF names (implicitfast)."""
    import mujoco

    from nlmpc_mj.config.schema import MismatchConfig
    from nlmpc_mj.plants import model

    for name, path in robot.shipped_robots().items():
        own = mujoco.MjModel.from_xml_path(str(path))
        assert own.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        assert model.build_model(MismatchConfig(), 0.002, name).opt.integrator == own.opt.integrator


def test_castor_friction_slows_the_turn_in_place_by_the_friction_moment_it_costs():
    """Turning in place drags the castor sideways (10 cm behind the axle). Its friction mu N_c needs a wheel
    torque tau = mu N_c L r / b against it, which the P loop gives with a wheel-speed error tau / kv, so the
    yaw rate drops by 2 r tau / (kv b). MuJoCo's pyramidal friction cone gives between 1/sqrt(2) and all of
    mu N_c (measured 0.88 of it); the drop is linear in mu. The nominal castor is frictionless."""
    nominal = yaw_rate_in_place()
    assert nominal == pytest.approx(1.0, abs=0.005)
    drops = {}
    for mu in (0.1, 0.2):
        tau = mu * castor_load() * NOMINAL.castor_offset * NOMINAL.wheel_radius / NOMINAL.track_width
        coulomb = 2 * NOMINAL.wheel_radius * tau / (NOMINAL.kv * NOMINAL.track_width)  # 0.056 rad/s at mu = 0.1
        drops[mu] = nominal - yaw_rate_in_place(f"plant.mismatch.castor_friction=[{mu}, 0.0, 0.0]")
        assert coulomb / np.sqrt(2) <= drops[mu] <= coulomb
    assert drops[0.2] / drops[0.1] == pytest.approx(2.0, rel=0.05)


def normal_forces(p) -> dict[str, float]:
    """Normal force [N] on each collision geom touching the floor, from MuJoCo's contact solution."""
    import mujoco

    m, d = p.model, p.data
    out: dict[str, float] = {}
    force = np.zeros(6)
    for i in range(d.ncon):
        contact = d.contact[i]
        mujoco.mj_contactForce(m, d, i, force)
        name = next(m.geom(g).name for g in (contact.geom1, contact.geom2) if m.geom(g).name != FLOOR)
        out[name] = out.get(name, 0.0) + float(force[0])
    return out


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.02, -0.01), (-0.03, 0.02)])
def test_the_centre_of_mass_splits_the_weight_between_wheels_and_castor_by_statics(offset):
    """At rest the three contacts carry the weight: sum N = M g and the moments about x and y balance,
    three equations for three forces, solved here from robot.py's geometry (wheels at (0, +-b/2), castor at
    (-L, 0), chassis centre of mass at (COM_OFFSET + dx, dy)). Nominal: 5.15 N on the castor, 5.76 N on each
    wheel."""
    dx, dy = offset
    p = mujoco_plant(f"plant.mismatch.com_offset=[{dx}, {dy}]")
    p.apply(np.zeros(2))
    p.advance(round(1.0 / p.timestep))  # settle on the floor
    mass = NOMINAL.chassis_mass + 2 * NOMINAL.wheel_mass
    com = np.array([NOMINAL.com_offset + dx, dy]) * NOMINAL.chassis_mass / mass
    b, L = NOMINAL.track_width, NOMINAL.castor_offset
    A = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, -L], [b / 2, -b / 2, 0.0]])  # left, right, castor
    expected = np.linalg.solve(A, mass * NOMINAL.gravity * np.array([1.0, *com]))
    got = normal_forces(p)
    assert set(got) == {"left_wheel_collision", "right_wheel_collision", "castor_collision"}
    measured = [got["left_wheel_collision"], got["right_wheel_collision"], got["castor_collision"]]
    np.testing.assert_allclose(measured, expected, rtol=0.01)
    assert expected[2] == pytest.approx(castor_load(dx))  # the lever rule alone gives the castor's share
    if offset == (0.0, 0.0):
        np.testing.assert_allclose(expected, [5.763, 5.763, 5.150], atol=1e-3)


@pytest.mark.parametrize("scale", [0.5, 2.0, 4.0])
def test_chassis_mass_scale_scales_the_yaw_inertia_so_a_torque_turns_it_slower(scale):
    """Off the floor, without gravity, a yaw torque on the chassis turns the whole robot about its centre of
    mass: alpha = tau / I_z with I_z = s I_c + s m_c (x_c - X)^2 + 2 (I_w + m_w (X^2 + (b/2)^2)), X the
    robot's centre of mass (robot.py's constants; the chassis inertia scales with its mass)."""
    import dataclasses

    import mujoco

    from nlmpc_mj.config.schema import MismatchConfig
    from nlmpc_mj.plants.model import build_model

    def yaw_acceleration(s: float) -> float:
        model = build_model(dataclasses.replace(MismatchConfig(), chassis_mass_scale=s), 0.002)
        model.opt.gravity[:] = 0.0
        data = mujoco.MjData(model)
        data.qpos[2] = 1.0  # well above the floor: no contacts
        data.xfrc_applied[model.body("chassis").id, 5] = 0.01  # [N m] about z
        mujoco.mj_forward(model, data)
        assert data.ncon == 0
        return float(data.qacc[5])

    def yaw_inertia(s: float) -> float:
        m_c, x_c = s * NOMINAL.chassis_mass, NOMINAL.com_offset
        X = m_c * x_c / (m_c + 2 * NOMINAL.wheel_mass)
        return (
            s * NOMINAL.chassis_yaw_inertia
            + m_c * (x_c - X) ** 2
            + 2 * (NOMINAL.wheel_yaw_inertia + NOMINAL.wheel_mass * (X**2 + (NOMINAL.track_width / 2) ** 2))
        )

    assert yaw_acceleration(scale) == pytest.approx(0.01 / yaw_inertia(scale), rel=1e-6)
    assert yaw_acceleration(1.0) / yaw_acceleration(scale) == pytest.approx(yaw_inertia(scale) / yaw_inertia(1.0))
