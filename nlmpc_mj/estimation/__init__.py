"""State estimation and delay compensation: what the controller sees of the robot (docs/estimation.md).

:class:`~nlmpc_mj.estimation.observer.Observer` sits between the plant's sensors (the measured pose, the
wheel encoders) and the controller; its filter is an EKF (:mod:`.ekf`) or a moving-horizon estimator
(:mod:`.mhe`), both on the differential-drive odometry of :mod:`.odometry`, built by the entry of
``estimator.type`` in :data:`ESTIMATORS` (:mod:`.filters`), which also names its options class.
"""

from __future__ import annotations

from nlmpc_mj import robot
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.estimation.filters import ESTIMATORS, Filter, make_filter
from nlmpc_mj.estimation.observer import Estimate, Observer

__all__ = ["ESTIMATORS", "Estimate", "Filter", "Observer", "make_filter", "make_observer"]


def make_observer(cfg: ExperimentConfig) -> Observer | None:
    """The observer a config asks for (an estimator, delay compensation or both), or None: the controller
    then sees the measurement."""
    if cfg.estimator.type == "none" and not cfg.controller.delay_compensation:
        return None
    desc = robot.describe(cfg.plant.robot)
    return Observer(cfg, desc.wheel_radius, desc.track_width)
