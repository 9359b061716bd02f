"""The estimator registry (nlmpc_mj.estimation.filters): each name, its options class and the filter it builds."""

import dataclasses

import numpy as np
import pytest

from nlmpc_mj.config.schema import ESTIMATOR_CLASSES, EkfConfig, EstimatorConfig, MheConfig
from nlmpc_mj.estimation import ESTIMATORS, make_filter
from nlmpc_mj.estimation.ekf import Ekf
from nlmpc_mj.registry import PluginError

SHARED = {
    "type",
    "measurement_std",
    "encoder_std",
    "process_std",
    "initial_std",
    "estimate",
    "parameter_std",
    "initial_parameter_std",
}


def _keys(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def test_each_estimator_names_its_options_class():
    assert ESTIMATORS.shipped() == ESTIMATORS.names() == ["none", "ekf", "mhe"]
    classes = {name: ESTIMATORS.entry(name).config_class for name in ESTIMATORS.names()}
    assert classes == {"none": EstimatorConfig, "ekf": EkfConfig, "mhe": MheConfig}
    assert set(ESTIMATOR_CLASSES) == set(classes.values())
    for name, cls in classes.items():
        assert cls().type == name  # each class's default type is its own name


def test_the_shared_keys_are_the_base_class_and_the_horizon_the_mhes_only():
    assert _keys(EstimatorConfig) == _keys(EkfConfig) == SHARED
    assert _keys(MheConfig) == SHARED | {"horizon"}
    assert MheConfig().horizon == 10
    assert issubclass(EkfConfig, EstimatorConfig) and issubclass(MheConfig, EstimatorConfig)


def test_an_unknown_name_lists_the_three_and_no_plugin_form():
    with pytest.raises(PluginError) as info:
        ESTIMATORS.entry("kalman")
    assert str(info.value) == "unknown type 'kalman'; valid: none, ekf, mhe"
    with pytest.raises(PluginError):
        ESTIMATORS.resolve("os:getcwd")  # estimators are shipped names only: module:attr is not imported


def test_the_filter_built_is_the_one_the_type_names_with_its_options():
    pose = np.array([0.1, -0.2, 0.3])
    assert make_filter(EstimatorConfig(), 0.035, 0.15, 0.002, pose) is None
    ekf = make_filter(EkfConfig(initial_std=(0.1, 0.2, 0.3), estimate=("track_width_scale",)), 0.035, 0.15, 0.002, pose)
    assert isinstance(ekf, Ekf)
    np.testing.assert_array_equal(ekf.pose, pose)
    np.testing.assert_allclose(np.diag(ekf.P), [0.01, 0.04, 0.09, 0.05**2])  # initial_std^2, initial_parameter_std^2
    from nlmpc_mj.estimation.mhe import Mhe

    mhe = make_filter(MheConfig(horizon=4), 0.035, 0.15, 0.002, pose)
    assert isinstance(mhe, Mhe) and mhe.horizon == 4


def test_options_of_another_estimator_built_by_hand_are_refused():
    with pytest.raises(TypeError, match="'mhe' needs MheConfig, got EstimatorConfig"):
        make_filter(EstimatorConfig(type="mhe"), 0.035, 0.15, 0.002, np.zeros(3))
