"""The robots: every shipped MJCF compiles, rests and steps cleanly, its model card states its compiled values,
and its description (robot.describe) agrees with what MuJoCo computes from the model; a robot written here
with MjSpec is described and driven; bad robots are one-line config errors."""

import dataclasses
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from paths import MUJOCO, ROOT

from nlmpc_mj import load_config, robot, run_experiment
from nlmpc_mj.cli import main
from nlmpc_mj.errors import ConfigError
from nlmpc_mj.plants.model import scene_spec

SHIPPED = list(robot.shipped_robots())
CARDS = ROOT / "docs" / "robots"
_ROW = re.compile(r"^\| `(\w+)` \| ([^|]+?) \|")


def scene_model(name: str) -> mujoco.MjModel:
    """The robot on the floor, as the plant builds it (nominal)."""
    return scene_spec(robot.robot_file(name)).compile()


def warnings(data):
    return {
        mujoco.mjtWarning(i).name: int(data.warning[i].number)
        for i in range(len(data.warning))
        if data.warning[i].number
    }


def rest(model: mujoco.MjModel, seconds: float = 1.0) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    return data


def card_values(name: str) -> dict[str, str]:
    """The ``| `field` | value |`` rows of a robot's model card (docs/robots/<name>.md)."""
    rows = {}
    for line in (CARDS / f"{name}.md").read_text().splitlines():
        match = _ROW.match(line)
        if match:
            rows[match[1]] = match[2].strip()
    return rows


def test_both_robots_are_shipped():
    assert {"diffdrive", "turtlebot3_burger"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_the_model_card_states_every_compiled_value(name):
    """docs/robots/<name>.md has a row for every RobotDescription field, equal to the compiled model's value."""
    desc = robot.describe(name)
    card = card_values(name)
    fields = [f.name for f in dataclasses.fields(desc)]
    assert sorted(card) == sorted(fields)
    assert card["name"] == desc.name
    for field in fields[1:]:
        assert float(card[field]) == pytest.approx(getattr(desc, field), rel=1e-4, abs=1e-12), field


@pytest.mark.parametrize("name", SHIPPED)
def test_rests_with_zero_control_and_no_warnings(name):
    model = scene_model(name)
    data = rest(model)
    start = data.qpos[:3].copy()
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.qpos[:3] - start) < 1e-6
    assert warnings(data) == {}


@pytest.mark.parametrize("name", SHIPPED)
def test_steps_under_random_controls_without_warnings(name):
    """The menagerie test: 2 s of random in-range controls, no warnings, and the robot stays upright."""
    model = scene_model(name)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    for i in range(int(2.0 / model.opt.timestep)):
        if i % 50 == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
        assert warnings(data) == {}
    assert np.all(np.isfinite(data.qpos))
    assert data.xmat[model.body("chassis").id][8] > np.cos(0.5)  # z axis within 0.5 rad of vertical


@pytest.mark.parametrize("name", SHIPPED)
def test_the_description_agrees_with_mujocos_own_quantities(name):
    """Mass, geometry and the centre of mass from MuJoCo's kinematics and subtree sums at rest, against the
    description read from the model's fields."""
    desc = robot.describe(name)
    model = scene_model(name)
    data = rest(model)
    chassis = model.body("chassis").id
    assert model.body_subtreemass[chassis] == pytest.approx(desc.chassis_mass + 2 * desc.wheel_mass)
    left, right = (data.xpos[model.body(f"{s}_wheel").id] for s in ("left", "right"))
    assert np.linalg.norm(left - right) == pytest.approx(desc.track_width, rel=1e-6)
    # Resting on the floor: wheel centres at the wheel radius, the robot's centre of mass at com_height,
    # within the contacts' softness (0.2 mm).
    assert left[2] == pytest.approx(desc.wheel_radius, abs=2e-4)
    assert data.subtree_com[chassis][2] == pytest.approx(desc.com_height, abs=2e-4)
    castor = data.geom_xpos[model.geom("castor_collision").id]
    axle = (left + right) / 2
    assert np.hypot(*(castor - axle)[:2]) == pytest.approx(desc.castor_offset, rel=1e-3)
    # The centre of mass is inside the support triangle (0, +-b/2), (-L, 0).
    com = data.subtree_com[chassis][:2] - axle[:2]
    assert -desc.castor_offset < com[0] < 0
    assert abs(com[1]) < desc.track_width / 2 * (1 + com[0] / desc.castor_offset)
    assert np.linalg.norm(model.opt.gravity) == pytest.approx(desc.gravity)


def test_the_default_robots_description_is_its_mjcf_values():
    """diffdrive.xml's numbers, as written in the file (mjcf/README.md's model card)."""
    d = robot.describe()
    assert (d.name, d.wheel_radius, d.track_width, d.chassis_mass, d.wheel_mass) == ("diffdrive", 0.035, 0.15, 1.5, 0.1)
    assert (d.torque_limit, d.speed_limit, d.kv, d.castor_offset, d.com_offset) == (0.15, 70.0, 0.1, 0.1, -0.035)
    assert d.wheel_spin_inertia == 0.0000613 + 0.00001
    assert d == robot.describe("diffdrive") == robot.describe(robot.MJCF_DIR / "diffdrive.xml")


def test_the_turtlebot_has_robotis_published_geometry_and_mass():
    """ROBOTIS: wheel radius 0.033 m and separation 0.160 m (turtlebot3_bringup burger.yaml), about 1 kg
    (e-Manual), XL430-W250 stall torque 1.4 N m and no-load speed 57 rev/min at 11.1 V (e-Manual)."""
    d = robot.describe("turtlebot3_burger")
    assert (d.wheel_radius, d.track_width, d.torque_limit) == (0.033, 0.16, 1.4)
    assert d.chassis_mass + 2 * d.wheel_mass == pytest.approx(1.0, abs=0.01)
    assert d.speed_limit == pytest.approx(57 * 2 * np.pi / 60, abs=1e-3)
    assert d.kv == pytest.approx(1.4 / d.speed_limit, rel=1e-3)


def test_closed_loop_fig07_in_mujoco_reaches_the_origin(paper_config):
    """Issue 3's nominal closed-loop check: within 0.02 m and 0.05 rad of the origin after 10 s."""
    r = run_experiment(paper_config("fig07_exponential", 'plant.type="mujoco"'))
    assert r.metrics["status"] == "completed"
    assert r.metrics["final_position_error"] < 0.02
    assert r.metrics["final_heading_error"] < 0.05
    assert r.metrics["physics_warnings"] == {}
    assert r.metrics["robot"] == robot.describe().as_dict()


@pytest.mark.parametrize("name", SHIPPED)
def test_derived_limits_equal_values_computed_from_the_compiled_model(name):
    """robot.limits() from the description, against MuJoCo's own mass matrix, contact forces and limits."""
    limits = robot.limits(name)
    model = scene_model(name)
    data = rest(model)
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
    assert forward @ M @ forward == pytest.approx(limits.forward_mass, rel=1e-4)
    assert yaw @ M @ yaw == pytest.approx(limits.yaw_inertia, rel=1e-4)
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
    assert 2 * tau / (r * forward @ M @ forward) == pytest.approx(limits.forward_accel_torque, rel=1e-4)
    assert tau * b / (r * yaw @ M @ yaw) == pytest.approx(limits.yaw_accel_torque, rel=1e-4)
    assert forward @ M @ forward * r**2 / (2 * kv) == pytest.approx(limits.forward_time_constant, rel=1e-4)
    assert 2 * yaw @ M @ yaw * r**2 / (kv * b**2) == pytest.approx(limits.yaw_time_constant, rel=1e-4)
    # Grip without load transfer bounds the grip-limited accelerations from above.
    assert limits.forward_accel_grip < mu * np.linalg.norm(model.opt.gravity) * wheels / weight


WHEEL_RADIUS = 0.05
"""The test robot's wheel radius [m]: the default robot's, from 0.035 m."""


def write_big_wheel_robot(folder: Path) -> Path:
    """The default robot with 0.05 m wheels, written with MjSpec: wheel geoms, the chassis' resting height,
    the castor (so that it still touches the floor) and the home keyframe moved with the radius."""
    spec = mujoco.MjSpec.from_file(str(robot.robot_file("diffdrive")))
    spec.modelname = "big_wheels"
    rise = WHEEL_RADIUS - robot.describe().wheel_radius
    for side in ("left", "right"):
        spec.geom(f"{side}_wheel_collision").size[0] = WHEEL_RADIUS
        spec.geom(f"{side}_wheel_visual").size[0] = WHEEL_RADIUS
    spec.body("chassis").pos[2] = WHEEL_RADIUS
    for name in ("castor_collision", "castor_visual"):
        spec.geom(name).pos[2] -= rise
    spec.key("home").qpos[2] = WHEEL_RADIUS
    path = folder / "big_wheels.xml"
    path.write_text(spec.to_xml())
    return path


def test_a_robot_written_with_mjspec_is_described_from_its_file(tmp_path):
    path = write_big_wheel_robot(tmp_path)
    desc = robot.describe(path)
    nominal = robot.describe()
    assert desc.name == "big_wheels"
    assert desc.wheel_radius == pytest.approx(WHEEL_RADIUS)
    assert dataclasses.replace(desc, name=nominal.name, wheel_radius=nominal.wheel_radius, com_height=0.035) == (
        dataclasses.replace(nominal, com_height=0.035)
    )
    assert desc.com_height == pytest.approx(WHEEL_RADIUS)  # every centre of mass at axle height
    # The wheel-speed mapping uses it: u = 0.1 m/s on 0.05 m wheels is 2 rad/s.
    assert robot.wheel_speeds(0.1, 0.0, desc) == pytest.approx((2.0, 2.0))
    # Its limits follow: full torque over a larger radius accelerates less.
    assert robot.limits(path).forward_accel_torque < robot.limits().forward_accel_torque


def test_fig07_with_robot_feasible_limits_converges_on_the_big_wheel_robot(tmp_path):
    """mujoco/fig07_feasible (du_max and lateral_accel_max = "robot") on 0.05 m wheels: within 0.02 m and
    0.05 rad of the origin after 10 s, the same tolerance as the default robot's fig. 7 check, with the
    robot's own (resolved) limits and its description in metrics.json."""
    path = write_big_wheel_robot(tmp_path)
    cfg = load_config(MUJOCO / "fig07_feasible.toml", [f"plant.robot='{path}'"])
    assert cfg.plant.robot == str(path)
    limits = robot.limits(path)
    assert cfg.controller.du_max == limits.du_max(cfg.controller.dt)
    assert cfg.controller.lateral_accel_max == limits.lateral_accel_max
    r = run_experiment(cfg)
    assert r.metrics["status"] == "completed"
    assert r.metrics["final_position_error"] < 0.02
    assert r.metrics["final_heading_error"] < 0.05
    assert r.metrics["physics_warnings"] == {}
    assert r.metrics["robot"]["wheel_radius"] == pytest.approx(WHEEL_RADIUS)
    assert r.metrics["robot"]["name"] == "big_wheels"
    # The chassis rests at the new wheel radius: the plant's pose height follows the wheels.
    assert r.metrics["max_pitch"] < 0.1


def test_a_relative_robot_path_is_resolved_against_the_config_files_folder(tmp_path, monkeypatch):
    write_big_wheel_robot(tmp_path)
    config = tmp_path / "exp" / "big.toml"
    config.parent.mkdir()
    config.write_text('[plant]\ntype = "mujoco"\nrobot = "../big_wheels.xml"\n')
    monkeypatch.chdir(ROOT)
    assert load_config(config).plant.robot == str((tmp_path / "big_wheels.xml").resolve())
    # A --set override is relative to the working folder.
    monkeypatch.chdir(tmp_path)
    assert load_config(config, ["plant.robot=big_wheels.xml"]).plant.robot == str(tmp_path / "big_wheels.xml")


def _broken(tmp_path: Path, edit) -> Path:
    spec = mujoco.MjSpec.from_file(str(robot.robot_file("diffdrive")))
    spec.delete(spec.key("home"))  # optional, and sized for the intact robot
    edit(spec)
    path = tmp_path / "broken.xml"
    path.write_text(spec.to_xml())
    return path


def _no_left_actuator(spec):
    spec.delete(spec.actuator("left_wheel"))


def _castor_renamed(spec):
    spec.geom("castor_collision").name = "ball"


def _extra_joint(spec):
    mast = spec.body("chassis").add_body(name="mast")
    mast.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0], contype=0, conaffinity=0)
    mast.add_joint(name="mast", type=mujoco.mjtJoint.mjJNT_HINGE)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_no_left_actuator, "no actuator named 'left_wheel'"),
        (_castor_renamed, "no geom named 'castor_collision'"),
        (_extra_joint, "exactly 3 joints"),
    ],
)
def test_a_robot_that_breaks_the_naming_convention_names_the_missing_element(tmp_path, edit, message):
    path = _broken(tmp_path, edit)
    with pytest.raises(ConfigError) as info:
        load_config("x.toml", [f"plant.robot='{path}'"], text="")
    assert info.value.key == "plant.robot"
    assert "breaks the naming convention (mjcf/README.md)" in info.value.problem and message in info.value.problem


def cli_error(tmp_path, capsys, robot_value: str) -> str:
    config = tmp_path / "bad.toml"
    config.write_text(f'[plant]\ntype = "mujoco"\nrobot = "{robot_value}"\n')
    assert main(["run", str(config), "--out", str(tmp_path / "out"), "--no-rrd"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err]
    assert err.startswith(f"error: {config}: plant.robot: ")
    assert not (tmp_path / "out").exists()
    return err


def test_an_unknown_robot_name_lists_the_shipped_ones(tmp_path, capsys):
    err = cli_error(tmp_path, capsys, "turtlebot4")
    assert "unknown robot 'turtlebot4'; shipped robots: diffdrive, turtlebot3_burger" in err


def test_a_missing_robot_file_is_one_line(tmp_path, capsys):
    err = cli_error(tmp_path, capsys, "robots/none.xml")
    assert f"robot file not found: {tmp_path / 'robots' / 'none.xml'}" in err


def test_a_robot_file_that_does_not_compile_gives_mujocos_message_in_one_line(tmp_path, capsys):
    (tmp_path / "bad_robot.xml").write_text('<mujoco>\n  <worldbody>\n    <body name="chassis">\n</mujoco>\n')
    err = cli_error(tmp_path, capsys, "bad_robot.xml")
    assert "bad_robot.xml does not compile: " in err and "XML" in err


def test_a_robot_that_breaks_the_convention_exits_the_cli_with_one_line(tmp_path, capsys):
    path = _broken(tmp_path, _no_left_actuator)
    err = cli_error(tmp_path, capsys, path.name)
    assert "breaks the naming convention (mjcf/README.md): no actuator named 'left_wheel'" in err


def readme_robot(folder: Path) -> Path:
    """mjcf/README.md's minimal robot (its first xml block), written to ``folder``."""
    xml = re.search(r"```xml\n(.*?)```", (ROOT / "mjcf" / "README.md").read_text(), re.S)[1]
    path = folder / "minimal.xml"
    path.write_text(xml)
    return path


def test_the_minimal_robot_of_mjcf_readme_runs_the_default_experiment_without_tipping(tmp_path):
    """The default experiment (fig. 7 in MuJoCo, no "robot" limits: it reverses at full torque first) for 3 s on
    the page's robot: completed, not tipped, pitch below 0.1 rad (measured 0.020 over the 10 s run; with the
    former 0.2 N m per wheel it tipped at 0.2 s, pitch 0.51 rad)."""
    from nlmpc_mj.config.experiments import DEFAULT_EXPERIMENT

    path = readme_robot(tmp_path)
    r = run_experiment(load_config(DEFAULT_EXPERIMENT, [f"plant.robot='{path}'", "duration=3.0"]))
    assert r.metrics["status"] == "completed" and r.metrics["simulated_time"] == pytest.approx(3.0)
    assert not r.metrics["tipped"] and r.metrics["max_pitch"] < 0.1 and r.metrics["max_roll"] < 0.1


def test_the_minimal_robot_of_mjcf_readme_is_described_and_driven_to_the_origin(tmp_path):
    """mjcf/README.md's example robot: its stated geometry is read back, and fig. 7 with its "robot" limits
    ends within 0.02 m and 0.05 rad of the origin."""
    path = readme_robot(tmp_path)
    d = robot.describe(path)
    assert (d.wheel_radius, d.track_width, d.chassis_mass, d.castor_offset) == (0.04, 0.2, 1.0, 0.1)
    r = run_experiment(load_config(MUJOCO / "fig07_feasible.toml", [f"plant.robot='{path}'"]))
    assert r.metrics["status"] == "completed"
    assert r.metrics["final_position_error"] < 0.02 and r.metrics["final_heading_error"] < 0.05


@pytest.mark.parametrize("fraction", [0.4, 0.6, 0.8])
@pytest.mark.parametrize("name", SHIPPED)
def test_a_full_reversal_keeps_the_wheels_within_their_speed_limit(name, fraction):
    """From rest to +u0 for 0.2 s, then -u0 (u0: a fraction of the wheel-speed limit at the rim): the skidding
    wheels must not overshoot their speed limit, and the robot reaches -u0 within 1 s. A wheel whose full
    torque crosses its saturation band within one physics step (I_spin < kv h) chatters between the torque
    limits instead: at 2 ms the TurtleBot3 with a 1e-5 kg m^2 armature reached 13 times its limit at 0.6 and 0.7."""
    from nlmpc_mj.plants import make_plant

    desc = robot.describe(name)
    u0 = fraction * desc.speed_limit * desc.wheel_radius
    cfg = load_config("r.toml", text=f'initial_state = [0.0, 0.0, 0.0]\n[plant]\ntype = "mujoco"\nrobot = "{name}"\n')
    plant = make_plant(cfg)
    plant.advance(round(0.5 / plant.timestep))  # settle on the floor
    plant.velocity_log = []
    plant.apply(np.array([u0, 0.0]))
    plant.advance(round(0.2 / plant.timestep))
    plant.apply(np.array([-u0, 0.0]))
    plant.advance(round(1.0 / plant.timestep))
    plant.flush()
    wheels = np.concatenate([w for w, _ in plant.velocity_log])
    achieved = np.concatenate([a for _, a in plant.velocity_log])
    assert np.abs(wheels).max() <= desc.speed_limit
    assert achieved[-1, 0] == pytest.approx(-u0, rel=0.05)


TB3_EXPERIMENTS = ("robots/turtlebot3_burger/fig07_exponential", "robots/turtlebot3_burger/fig11_tracking_exponential")


@pytest.mark.parametrize("name", TB3_EXPERIMENTS)
def test_the_turtlebot_experiments_ask_only_for_wheel_speeds_it_has(name):
    """Listed, loaded by name, on the TurtleBot3; their bounds keep every wheel-speed target below its no-load
    speed, and the circle's reference inputs are inside the bounds."""
    from nlmpc_mj.config.experiments import list_experiments

    assert name in list_experiments()
    cfg = load_config(name)
    desc = robot.describe(cfg.plant.robot)
    assert cfg.plant.robot == "turtlebot3_burger" and cfg.plant.type == "mujoco"
    u, w = cfg.controller.u_bounds[1], cfg.controller.w_bounds[1]
    assert max(robot.wheel_speeds(u, w, desc)) < desc.speed_limit
    if cfg.reference.type == "circle":
        u_r = 2 * np.pi * cfg.reference.radius / cfg.reference.period
        assert u_r < u and u_r / cfg.reference.radius < w


@pytest.mark.parametrize(("name", "tolerance"), list(zip(TB3_EXPERIMENTS, (0.01, 0.001), strict=True)))
def test_the_paper_nlmpc_stabilises_and_tracks_on_the_turtlebot(name, tolerance):
    """Nominal: 3.5 mm from the origin after fig. 7's 20 s, 0.12 mm from the circle after 2.5 laps
    (docs/robots/turtlebot3_burger.md); asserted within 10 mm and 1 mm."""
    r = run_experiment(load_config(name))
    assert r.metrics["status"] == "completed"
    assert r.metrics["final_position_error"] < tolerance
    assert r.metrics["physics_warnings"] == {}
    assert r.metrics["robot"]["name"] == "turtlebot3_burger"
