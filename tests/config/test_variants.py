"""Typed variants (nlmpc_mj.config.variants.with_values): the config a file with the same values loads as, the
loader's errors, and a round trip through pickle into a process that cannot import the plug-in."""

import pickle
import subprocess
import sys

import pytest
from plugin_example import write_plugin

from nlmpc_mj import ConfigError, load_config, with_values
from nlmpc_mj.config.load import config_to_dict
from nlmpc_mj.config.overrides import parse_override
from nlmpc_mj.config.schema import AstolfiConfig, ControllerConfig, EkfConfig, EstimatorConfig, MheConfig, SamsonConfig

FIG07 = "paper/fig07_exponential"
FEASIBLE = "mujoco/fig07_feasible"


def _values(overrides: list[str]) -> dict:
    return dict(parse_override(item) for item in overrides)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        (FIG07, ["plant.mismatch.track_width_scale=1.1", "seed=3"]),
        (FIG07, ['controller.type="samson"']),  # the file's MPC keys dropped, dt kept (the file gives it)
        ("paper/fig03_samson", ['controller.type="nlmpc"']),  # dt: the file gives none: 0.2 again, not the step
        ("paper/fig03_samson", ["plant.timestep=0.002"]),  # a feedback law's dt follows the plant's step
        (FEASIBLE, ["controller.dt=0.4"]),  # du_max = "robot" resolved again at the new dt
        (FIG07, ['controller.model="dynamic"', "controller.dt=0.1"]),  # accel_max = "robot" by default
        (FIG07, ['reference={type="circle", radius=0.3}', "controller.prediction_horizon=12"]),
        (FIG07, ["plant.mismatch.push={time=2.0}", 'plant.type="mujoco"']),
        (FIG07, ['controller.type="linearised"']),  # its own qp_solver default, qrqp
        (FIG07, ['estimator.type="mhe"', "estimator.horizon=5"]),
        ("remedies/fig07_noise_delay_mhe", ['estimator.type="ekf"']),  # the file's horizon dropped
        ("remedies/fig07_noise_delay_ekf", ['estimator.type="mhe"', "estimator.encoder_std=0.2"]),
        # a whole table replaces the file's, as --set does: the file's other mismatch keys go back to nominal
        ("remedies/fig07_noise_delay_ekf", ["plant.mismatch={measurement_delay=0.05}"]),
        ("remedies/fig07_noise_delay_ekf", ["plant.mismatch.measurement_delay=0.05"]),  # one key: the rest kept
        (FIG07, ['reference={type="setpoint", pose=[0.1, 0.0, 0.0]}']),
    ],
)
def test_a_variant_is_what_the_file_with_the_same_values_loads_as(name, overrides):
    expected = load_config(name, overrides)
    variant = with_values(load_config(name), _values(overrides))
    assert variant == expected and type(variant.controller) is type(expected.controller)
    assert config_to_dict(variant) == config_to_dict(expected)


def test_a_controller_switch_changes_the_options_class_and_keeps_the_shared_keys():
    base = load_config(FIG07, ["controller.u_bounds=[-1.0, 1.0]"])
    samson = with_values(base, {"controller.type": "samson", "controller.k1": 2.0})
    assert isinstance(samson.controller, SamsonConfig) and samson.controller.k1 == 2.0
    assert samson.controller.u_bounds == (-1.0, 1.0) and samson.controller.dt == 0.2  # given: kept
    astolfi = with_values(samson, {"controller.type": "astolfi"})
    assert isinstance(astolfi.controller, AstolfiConfig) and not hasattr(astolfi.controller, "k1")
    back = with_values(astolfi, {"controller.type": "nlmpc"})
    assert isinstance(back.controller, ControllerConfig) and back.controller.weight_growth == 1.0  # a default now
    assert base.controller.weight_growth == 2.0 and isinstance(base.controller, ControllerConfig)  # not changed


def test_an_estimator_switch_changes_the_options_class_and_keeps_the_shared_keys():
    base = load_config(FIG07, ["estimator.encoder_std=0.3"])
    assert type(base.estimator) is EstimatorConfig
    mhe = with_values(base, {"estimator.type": "mhe", "estimator.horizon": 5})
    assert type(mhe.estimator) is MheConfig and mhe.estimator.horizon == 5
    assert mhe.estimator.encoder_std == 0.3  # given: kept
    ekf = with_values(mhe, {"estimator.type": "ekf"})
    assert type(ekf.estimator) is EkfConfig and not hasattr(ekf.estimator, "horizon")
    assert ekf.estimator.encoder_std == 0.3
    back = with_values(ekf, {"estimator.type": "mhe"})
    assert back.estimator.horizon == 10  # the default again: the switch to the EKF dropped the 5


def test_a_sweeps_controller_table_switches_the_estimator_over_the_base():
    """As sensor_noise.toml's nlmpc_mhe: the controller's table sets the type over a base with another one."""
    base = load_config("remedies/fig07_noise_delay_ekf")
    trial = with_values(base, {"estimator.type": "mhe", "seed": 3}, source="sweep.toml: controllers.nlmpc_mhe")
    assert trial.estimator == MheConfig() and trial.seed == 3
    assert trial.controller == base.controller


def test_the_robot_rate_bound_follows_a_new_dt():
    base = load_config(FEASIBLE)
    longer = with_values(base, {"controller.dt": 0.4})
    assert longer.controller.du_max == load_config(FEASIBLE, ["controller.dt=0.4"]).controller.du_max
    assert longer.controller.du_max != base.controller.du_max


@pytest.mark.parametrize(
    ("values", "key", "problem"),
    [
        ({"controller.dt": -1.0}, "controller.dt", "must be > 0, got -1.0"),
        ({"controller.horizn": 5}, "controller.horizn", "unknown key; valid keys: P, Q, R"),
        ({"plant.mismatch.mass": 2.0}, "plant.mismatch.mass", "unknown key; valid keys: actuation_delay"),
        ({"controller.prediction_horizon": 3}, "controller.prediction_horizon", "must be >= control_horizon (10)"),
        ({"controller.k1": 2.0}, "controller.k1", "needs controller.type = 'samson', not 'nlmpc'"),
        ({"controller.type": "samson", "controller.Q": 1.0}, "controller.Q", "not 'samson'"),
        (
            {"estimator.type": "ekf", "estimator.horizon": 5},
            "estimator.horizon",
            "needs estimator.type = 'mhe', not 'ekf'; valid keys: encoder_std, estimate,",
        ),
        ({"estimator.type": "kalman"}, "estimator.type", "unknown type 'kalman'; valid: none, ekf, mhe"),
        ({"estimator.horizn": 5}, "estimator.horizn", "unknown key; valid keys: encoder_std, estimate"),
    ],
)
def test_a_bad_value_is_the_loaders_one_line_error_against_the_variant(values, key, problem):
    with pytest.raises(ConfigError) as info:
        with_values(load_config(FIG07), values, source="sweep.toml")
    assert (info.value.source, info.value.key) == ("sweep.toml", key)
    assert problem in info.value.problem and "\n" not in str(info.value)


def test_a_problem_with_the_files_key_is_blamed_on_the_variants():
    """The file gives control_horizon 10; the variant's prediction horizon is what made it wrong."""
    with pytest.raises(ConfigError) as info:
        with_values(load_config(FIG07), {"controller.prediction_horizon": 3}, source="variant")
    assert info.value.one_line() == "variant: controller.prediction_horizon: must be >= control_horizon (10), got 3"


def test_a_plugin_config_crosses_into_a_process_that_cannot_import_the_plugin(tmp_path):
    """As a Dask worker receives it: unpickled before the plug-in's folder is on its path (the params are
    plain values), then the run imports the plug-in from controller.plugin_path."""
    folder = tmp_path / "mine"
    path = write_plugin(folder)
    cfg = with_values(load_config(path), {"controller.params.k_rho": 0.5, "seed": 4})
    assert dict(cfg.controller.params) == {"k_rho": 0.5, "k_alpha": 3.0, "k_beta": -1.5}
    blob = tmp_path / "cfg.pickle"
    blob.write_bytes(pickle.dumps(cfg))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    script = (
        "import pickle, sys\n"
        f"cfg = pickle.loads(open({str(blob)!r}, 'rb').read())\n"
        "assert 'gotogoal' not in sys.modules\n"
        f"again = pickle.loads(open({str(blob)!r}, 'rb').read())\n"
        "print(sorted(cfg.controller.params.items()), cfg.seed, again is not cfg and hash(cfg) == hash(again))\n"
        "from nlmpc_mj.loop import run_experiment\n"
        "print(run_experiment(cfg).metrics['status'])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=elsewhere, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["[('k_alpha', 3.0), ('k_beta', -1.5), ('k_rho', 0.5)] 4 True", "completed"]
    assert pickle.loads(blob.read_bytes()) == cfg


def test_a_config_built_in_python_keeps_its_values():
    """Nothing says which of its values were chosen: all were (none reverts to a default)."""
    from nlmpc_mj.config.schema import ExperimentConfig, PlantConfig

    cfg = ExperimentConfig(
        controller=ControllerConfig(dt=0.1, control_horizon=5, prediction_horizon=5, weight_growth=2.0),
        plant=PlantConfig(timestep=0.001),
        duration=2.0,
    )
    variant = with_values(cfg, {"seed": 2})
    assert variant.seed == 2 and variant.controller == cfg.controller and variant.duration == 2.0
