"""Config loading: defaults resolved, overrides applied, every kind of bad input rejected by key."""

import pytest

from nlmpc_mj import ConfigError, load_config, robot
from nlmpc_mj.config.load import config_to_dict
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP

MINIMAL = """
[controller]
weight_growth = 2.0
"""


def test_defaults_are_the_papers_and_resolved():
    cfg = load_config("minimal.toml", text=MINIMAL)
    c = cfg.controller
    assert cfg.name == "minimal"
    assert (c.dt, c.prediction_horizon, c.control_horizon) == (0.2, 10, 10)
    assert c.R == ((0.1, 0.0), (0.0, 0.1)) and c.P == ((0.0, 0.0), (0.0, 0.0))
    assert (c.u_bounds, c.w_bounds) == ((-2.0, 2.0), (-3.0, 3.0))
    assert cfg.initial_state == (-0.5, 0.5, 1.0) and cfg.initial_input == (0.1, 0.1)


def test_feedback_law_dt_defaults_to_the_plant_step():
    cfg = load_config("f.toml", text='[controller]\ntype = "samson"')
    assert cfg.controller.dt == cfg.plant.timestep == 0.001


def test_overrides_take_toml_literals_and_bare_words():
    cfg = load_config(
        "minimal.toml",
        ["controller.weight_growth=1.0", "controller.solver=sqp", "controller.Q=[1.0, 2.0, 3.0]", "seed=7"],
        text=MINIMAL,
    )
    assert cfg.controller.weight_growth == 1.0
    assert cfg.controller.solver == "sqp"
    assert cfg.controller.Q == ((1.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 3.0))
    assert cfg.seed == 7


def test_resolved_config_round_trips():
    cfg = load_config("minimal.toml", text=MINIMAL)
    again = load_config("again.toml", text=_to_toml(config_to_dict(cfg)))
    assert again == cfg


def _to_toml(d, prefix=""):
    lines, tables = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif v is not None:
            lines.append(f"{k} = {_lit(v)}")
    out = "\n".join(lines) + "\n"
    for k, v in tables:
        out += f"[{prefix}{k}]\n" + _to_toml(v, f"{prefix}{k}.")
    return out


def _lit(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v).replace("'", '"')
    if isinstance(v, list):
        return "[" + ", ".join(_lit(x) for x in v) + "]"
    return repr(v)


@pytest.mark.parametrize(
    ("overrides", "key", "fragment"),
    [
        (["controller.gain=1"], "controller.gain", "unknown key; valid keys:"),
        (["bogus=1"], "bogus", "unknown key"),
        (['controller.dt="fast"'], "controller.dt", "expected a number"),
        (["controller.prediction_horizon=2.5"], "controller.prediction_horizon", "expected an integer"),
        (["controller.prediction_horizon=0"], "controller.prediction_horizon", "must be >= 1"),
        (["controller.control_horizon=11"], "controller.control_horizon", "must be <= prediction_horizon"),
        (["controller.dt=0.0"], "controller.dt", "must be > 0"),
        (["controller.dt=-0.2"], "controller.dt", "must be > 0"),
        (["controller.u_bounds=[2.0, -2.0]"], "controller.u_bounds", "lower bound must be below"),
        (["controller.w_bounds=[1.0, 3.0]"], "controller.w_bounds", "must contain 0"),
        (["initial_state=[0.0, nan, 0.0]"], "initial_state", "must be finite"),
        (["initial_state=[0.0, 0.0]"], "initial_state", "expected a list of 3 numbers"),
        (["controller.weight_growth=inf"], "controller.weight_growth", "must be finite"),
        (['controller.solver="fmincon"'], "controller.solver", "valid: sqp, ipopt, rti"),
        (["controller.Q=[1.0, -1.0, 1.0]"], "controller.Q", "positive semi-definite"),
        (["controller.terminal_constraint=1"], "controller.terminal_constraint", "expected true or false"),
        (['reference.type="square"'], "reference.type", "unknown type"),
        (["controller.dt=0.0015"], "controller.dt", "whole multiple of plant.timestep"),
        (['plant.type="mujoco"', 'plant.integrator="rk4"'], "plant.integrator", "valid: implicitfast, implicit, RK4"),
        (['plant.integrator="RK4"'], "plant.integrator", "needs plant.type = 'mujoco'"),
        (['controller.type="samson"', 'reference.type="circle"'], "controller.type", "setpoint only"),
        (["controller=3"], "controller", "expected a table"),
        (["controller.du_max=[0.0, 1.0]"], "controller.du_max", "must be > 0"),
        (["reference.type=[1]"], "reference.type", "unknown type"),
        (["controller.weight_growth=1e200"], "controller.weight_growth", "overflows"),
        (["plant.timestep=1e-300", "controller.dt=0.2"], "plant.timestep", "steps"),
        (["plant.timestep=1e-9", "controller.dt=0.2"], "plant.timestep", "steps"),
        (['name="../../etc"'], "name", "must be letters"),
        (["duration=10.3"], "duration", "whole number of samples"),
        (['reference.type="velocity"', 'reference.u_r="t/0"'], "reference.u_r", "not finite"),
        (
            ['controller.du_max="fast"'],
            "controller.du_max",
            "'fast' is not valid; valid: a list of 2 numbers or 'robot'",
        ),
        (["controller.du_max=1.0"], "controller.du_max", "expected a list of 2 numbers or 'robot', got 1.0"),
        (["controller.du_max=[-0.5, 1.0]"], "controller.du_max", "must be > 0, got -0.5 (or 'robot')"),
        (['controller.du_max="robot"', "controller.dt=0.02"], "controller.du_max", "allows no input change"),
        (["controller.lateral_accel_max=-1.0"], "controller.lateral_accel_max", "must be > 0"),
        (["controller.lateral_accel_max=0"], "controller.lateral_accel_max", "must be > 0"),
        (
            ['controller.lateral_accel_max="Robot"'],
            "controller.lateral_accel_max",
            "'Robot' is not valid; valid: a number or 'robot'",
        ),
        (["controller.lateral_accel_max=[1.0]"], "controller.lateral_accel_max", "expected a number or 'robot'"),
        (["controller.lateral_accel_max=true"], "controller.lateral_accel_max", "expected a number or 'robot'"),
        (['controller.type="samson"', "controller.lateral_accel_max=1.0"], "controller.lateral_accel_max", "MPC"),
        (['controller.qp_solver="osqp"'], "controller.qp_solver", "valid: daqp, qrqp"),
        (['requirements.up="always(tilt < 0.3)"'], "requirements.up", "need plant.type = 'mujoco'"),
        (['requirements.late="eventually[0,30](x < 1)"'], "requirements.late", "past the run's end"),
        (['requirements.cut="always[0,2](x < "'], "requirements.cut", "does not parse"),
        (['requirements.odd="always[0,0.3](x < 1)"'], "requirements.odd", "not a whole number"),
        (['requirements.pass="always(x < 1)"'], "requirements.pass", "[pass] rule"),
        (["requirements.n=3"], "requirements.n", "expected an STL formula"),
    ],
)
def test_bad_values_name_the_key_and_the_problem(overrides, key, fragment):
    """Each value comes from a --set: the error names that override (the file is fine)."""
    with pytest.raises(ConfigError) as info:
        load_config("bad.toml", overrides, text=MINIMAL)
    assert info.value.source == "--set"
    assert info.value.key == key
    assert info.value.override in overrides
    assert info.value.override.partition("=")[0] in (key, key.rpartition(".")[0])
    assert info.value.one_line().startswith(f"--set {info.value.override}: ")
    assert fragment in info.value.problem
    assert "\n" not in info.value.one_line()


def test_missing_file():
    with pytest.raises(ConfigError, match="file not found"):
        load_config("does/not/exist.toml")


def test_invalid_toml():
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config("broken.toml", text="duration = = 3")


def test_bad_expression_is_rejected_at_load_time():
    text = '[reference]\ntype = "velocity"\nu_r = "__import__(\'os\')"'
    with pytest.raises(ConfigError) as info:
        load_config("x.toml", text=text)
    assert info.value.key == "reference.u_r"


ROBOT_LIMITED = MINIMAL + 'du_max = "robot"\nlateral_accel_max = "robot"\n'


@pytest.mark.parametrize(
    "overrides",
    [[], ['plant.type="mujoco"'], ['plant.type="mujoco"', "plant.mismatch.chassis_mass_scale=2.0"]],
)
@pytest.mark.parametrize("dt", [0.1, 0.2])
def test_robot_limits_resolve_to_the_nominal_robots_numbers_on_either_plant(overrides, dt):
    cfg = load_config("robot.toml", [*overrides, f"controller.dt={dt}"], text=ROBOT_LIMITED)
    limits = robot.limits()
    assert cfg.controller.du_max == limits.du_max(dt)
    assert cfg.controller.lateral_accel_max == limits.lateral_accel_max
    assert all(isinstance(v, float) for v in cfg.controller.du_max)
    resolved = config_to_dict(cfg)["controller"]
    assert resolved["du_max"] == list(limits.du_max(dt))  # what metrics.json records
    assert load_config("again.toml", text=_to_toml(config_to_dict(cfg))) == cfg


def test_qp_solver_defaults_daqp_for_the_nlmpc_and_qrqp_for_the_linearised_mpc():
    assert load_config("n.toml", text=MINIMAL).controller.qp_solver == "daqp"
    linearised = ['controller.type="linearised"']
    assert load_config("l.toml", linearised, text=MINIMAL).controller.qp_solver == "qrqp"
    assert (
        load_config("l.toml", [*linearised, 'controller.qp_solver="daqp"'], text=MINIMAL).controller.qp_solver == "daqp"
    )


def test_unknown_top_level_key_lists_the_tables_too():
    with pytest.raises(ConfigError) as info:
        load_config("bad.toml", ["bogus=1"], text=MINIMAL)
    assert info.value.key == "bogus"
    assert info.value.problem == (
        "unknown key; valid keys: controller, description, duration, estimator, initial_input, initial_state, name, "
        "plant, reference, requirements, seed"
    )


@pytest.mark.parametrize(
    ("overrides", "key", "problem"),
    [
        (
            ["controller.horizn=5"],
            "controller.horizn",
            "unknown key; valid keys: P, Q, R, accel_max, accept_suboptimal, assumed_delay, control_horizon",
        ),
        (["plant.mismatch.mass=2.0"], "plant.mismatch.mass", "unknown key; valid keys: actuation_delay"),
        (['controller.dt="0.1"'], "controller.dt", "expected a number, got '0.1'"),
        (["initial_state=1.0"], "initial_state", "expected a list of 3 numbers, got 1.0"),
        (["controller.u_bounds=[-1.0, 0.0, 1.0]"], "controller.u_bounds", "expected a list of 2 numbers, got [-1.0"),
        (["controller.weight_growth=true"], "controller.weight_growth", "expected a number, got True"),
        (["controller.dt.x=1"], "controller.dt", "expected a number, got {'x': 1}"),
    ],
)
def test_the_measured_bad_inputs_keep_their_messages(overrides, key, problem):
    """Bad inputs as a user gives them, each with the converter's message (docs/config_validation.md, Conversion)."""
    with pytest.raises(ConfigError) as info:
        load_config("bad.toml", overrides, text=MINIMAL)
    assert (info.value.source, info.value.key) == ("--set", key)
    assert info.value.problem.startswith(problem)


EKF_HORIZON = (
    MINIMAL
    + """
[estimator]
type = "ekf"
horizon = 5
"""
)


def test_a_key_of_another_estimator_is_the_files_one_line_error_naming_the_type_and_the_valid_keys():
    """The MHE's window given to the EKF, as a Samson gain given to the NLMPC."""
    with pytest.raises(ConfigError) as info:
        load_config("ekf.toml", text=EKF_HORIZON)
    assert info.value.one_line() == (
        "ekf.toml: estimator.horizon: needs estimator.type = 'mhe', not 'ekf'; valid keys: encoder_std, estimate, "
        "initial_parameter_std, initial_std, measurement_std, parameter_std, process_std, type"
    )


def test_the_estimator_table_is_read_into_the_class_its_type_names():
    from nlmpc_mj.config.schema import EkfConfig, EstimatorConfig, MheConfig

    assert type(load_config("x.toml", text=MINIMAL).estimator) is EstimatorConfig
    mhe = load_config("x.toml", ['estimator.type="mhe"', "estimator.horizon=3"], text=MINIMAL).estimator
    assert type(mhe) is MheConfig and mhe.horizon == 3
    # A --set of the type keeps the file's keys the new type has and drops the others (as for controller.type).
    switched = load_config("x.toml", ['estimator.type="mhe"'], text=EKF_HORIZON).estimator
    assert type(switched) is MheConfig and switched.horizon == 5
    switched = load_config("x.toml", ['estimator.type="none"'], text=EKF_HORIZON).estimator
    assert type(switched) is EstimatorConfig and not hasattr(switched, "horizon")
    assert type(load_config("remedies/fig07_noise_delay_ekf").estimator) is EkfConfig


def test_a_bad_set_names_the_set():
    with pytest.raises(ConfigError) as info:
        load_config("bad.toml", ["controller.dt"], text=MINIMAL)
    assert (info.value.source, info.value.key) == ("--set", "controller.dt")
    assert info.value.problem == "expected KEY=VALUE, e.g. controller.dt=0.1"


def test_the_first_problem_is_reported_in_the_order_of_the_checks():
    # Both dt (not a multiple of the plant step) and du_max = "robot" at that dt are wrong: dt is reported,
    # as before the robot limits moved out of the resolved type.
    with pytest.raises(ConfigError) as info:
        load_config("bad.toml", ['controller.du_max="robot"', "controller.dt=0.0015"], text=MINIMAL)
    assert info.value.key == "controller.dt"


# Optional fields whose None is a meaning the user gives, not a default still to resolve.
MEANINGFUL_NONE = {
    "ControllerConfig": {
        "du_max": "no rate bound",
        "lateral_accel_max": "no bound",
        "position_box": "no box",
        "line_search_steps": "the QP solver's own count (and qrqp's own in the retry)",
        "assumed_delay": "no delay assumed (delay_compensation needs one)",
        "accel_max": "no acceleration bound (the loader gives the dynamic model 'robot')",
    },
    "MismatchConfig": {
        "wheel_torque_limit": "nominal",
        "wheel_friction": "nominal",
        "castor_friction": "frictionless",
        "push": "no push",
    },
}


def _config_classes():
    from nlmpc_mj.config import schema

    return [
        schema.ExperimentConfig,
        schema.ControllerConfig,
        schema.PlantConfig,
        schema.MismatchConfig,
        schema.PushConfig,
        *schema.REFERENCE_TYPES.values(),
    ]


@pytest.mark.parametrize("cls", _config_classes(), ids=lambda c: c.__name__)
def test_resolved_types_carry_no_unresolved_none_and_no_load_time_words(cls):
    import types
    import typing

    allowed = MEANINGFUL_NONE.get(cls.__name__, {})
    for name, hint in typing.get_type_hints(cls).items():
        members = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
        if type(None) in members:
            assert name in allowed, f"{cls.__name__}.{name}: {hint}"
        for member in members:
            if typing.get_origin(member) is typing.Literal:
                assert "robot" not in typing.get_args(member), f"{cls.__name__}.{name}: {hint}"


def test_the_fields_resolved_at_load_time_are_plain_numbers():
    import typing

    from nlmpc_mj.config.schema import ControllerConfig, PlantConfig

    assert typing.get_type_hints(ControllerConfig)["dt"] is float
    assert typing.get_type_hints(ControllerConfig)["control_horizon"] is int
    assert typing.get_type_hints(PlantConfig)["timestep"] is float
    cfg = load_config("minimal.toml", text=MINIMAL)
    assert type(cfg.controller.dt) is float and type(cfg.controller.control_horizon) is int
    assert type(cfg.plant.timestep) is float
    mujoco_step = load_config("m.toml", ['plant.type="mujoco"'], text=MINIMAL).plant.timestep
    assert type(mujoco_step) is float and mujoco_step == DEFAULT_TIMESTEP


def test_the_default_step_is_the_shipped_robots_own():
    """plant.timestep's default is each shipped MJCF's <option timestep>: a robot run as a file steps the same."""
    import mujoco

    for name, path in robot.shipped_robots().items():
        assert mujoco.MjModel.from_xml_path(str(path)).opt.timestep == DEFAULT_TIMESTEP, name


def test_configs_built_by_hand_must_give_the_resolved_fields():
    from nlmpc_mj.config.schema import ControllerConfig, ExperimentConfig, PlantConfig

    with pytest.raises(TypeError, match="'dt' and 'control_horizon'"):
        ControllerConfig()
    with pytest.raises(TypeError, match="'timestep'"):
        PlantConfig()
    with pytest.raises(TypeError, match="'controller' and 'plant'"):
        ExperimentConfig()
    ctrl = ControllerConfig(dt=0.2, prediction_horizon=6, control_horizon=4)
    cfg = ExperimentConfig(controller=ctrl, plant=PlantConfig(timestep=0.001))
    assert (cfg.control_dt, cfg.controller.m) == (0.2, 4)
    assert cfg == load_config(
        "experiment.toml",
        ["controller.prediction_horizon=6", "controller.control_horizon=4", 'name="experiment"'],
        text="",
    )


def test_field_metadata_keeps_the_doc_and_the_hints():
    import dataclasses

    from nlmpc_mj.config.schema import ControllerConfig

    meta = {f.name: f.metadata for f in dataclasses.fields(ControllerConfig)}
    assert meta["dt"]["doc"].startswith("Sample time in [s]") and meta["dt"]["positive"]
    assert meta["du_max"]["words"] == ("robot",) and meta["Q"]["matrix"] == 3


@pytest.mark.parametrize(("old", "new", "law"), [("samson_k1", "k1", "samson"), ("astolfi_p3", "p3", "astolfi")])
def test_a_feedback_gains_old_name_says_its_new_one(old, new, law):
    with pytest.raises(ConfigError) as info:
        load_config("paper/fig03_samson", [f"controller.{old}=2.0"])
    assert info.value.key == f"controller.{old}"
    assert f"now {new!r} with type = {law!r}" in info.value.problem


def test_a_files_requirements_load_and_a_bad_one_names_the_file_and_the_requirement():
    text = MINIMAL + '[requirements]\nreach = "eventually[0,10](position_error < 0.05)"\n'
    assert dict(load_config("r.toml", text=text).requirements) == {"reach": "eventually[0,10](position_error < 0.05)"}
    with pytest.raises(ConfigError) as info:
        load_config("r.toml", text=text.replace("position_error", "distance"))
    assert (info.value.source, info.value.key) == ("r.toml", "requirements.reach")
    assert "unknown signal 'distance'" in info.value.problem
