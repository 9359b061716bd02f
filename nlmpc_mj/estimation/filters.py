"""The estimators a config can name: :data:`ESTIMATORS`, each entry a factory of its filter and its options class.

``estimator.type`` is looked up here (by the loader for its options class, by the observer to build the
filter), so that an estimator is added by one registration, not by a branch in each. The names are shipped
only: no entry points, no ``module:attr``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, TypeVar

import numpy as np

from nlmpc_mj.config.schema import EkfConfig, EstimatorConfig, MheConfig
from nlmpc_mj.registry import Registry

__all__ = ["ESTIMATORS", "EstimatorFactory", "Filter", "make_filter"]

E = TypeVar("E", bound=EstimatorConfig)


class Filter(Protocol):
    """A filter of pose and scales on odometry (:class:`~nlmpc_mj.estimation.ekf.Ekf`, the MHE)."""

    estimated: list[int]
    """Indices into (sL, sR, sB) of the parameters estimated."""
    failures: int
    """Samples whose estimate failed (an MHE solve) and were dead-reckoned instead."""

    @property
    def scales(self) -> np.ndarray:
        """(sL, sR, sB): the estimates, and 1 for those not estimated."""
        ...

    @property
    def pose(self) -> np.ndarray:
        """The pose estimate [x, y, theta]."""
        ...

    def predict(self, sums: np.ndarray, steps: np.ndarray) -> None:
        """Dead-reckon arcs of summed wheel increments (m, 2) [rad] over ``steps`` (m,) plant steps each."""
        ...

    def correct(self, measured: np.ndarray) -> None:
        """Fuse a measured pose [x, y, theta]."""
        ...


EstimatorFactory = Callable[[EstimatorConfig, float, float, float, np.ndarray], Filter | None]
"""``factory(options, radius [m], track [m], timestep [s], first measured pose) -> Filter | None`` (None: no
filter, the controller sees the measurement)."""

ESTIMATORS: Registry[EstimatorFactory] = Registry("estimator.type", None)
"""The estimators a config can name."""


def _options(cfg: EstimatorConfig, cls: type[E]) -> E:
    """``cfg`` as the options class its entry names (the loader guarantees it).

    Raises:
        TypeError: options built by hand with another estimator's class.
    """
    if not isinstance(cfg, cls):
        raise TypeError(f"estimator.type {cfg.type!r} needs {cls.__name__}, got {type(cfg).__name__}")
    return cfg


def _none(cfg: EstimatorConfig, radius: float, track: float, timestep: float, pose: np.ndarray) -> Filter | None:
    return None


def _ekf(cfg: EstimatorConfig, radius: float, track: float, timestep: float, pose: np.ndarray) -> Filter:
    from nlmpc_mj.estimation.ekf import Ekf

    return Ekf(_options(cfg, EkfConfig), radius, track, timestep, pose)


def _mhe(cfg: EstimatorConfig, radius: float, track: float, timestep: float, pose: np.ndarray) -> Filter:
    from nlmpc_mj.estimation.mhe import Mhe  # CasADi: imported only when an MHE runs

    return Mhe(_options(cfg, MheConfig), radius, track, timestep, pose)


ESTIMATORS.register(
    "none", _none, "no filter: the controller sees the measurement", shipped=True, config_class=EstimatorConfig
)
ESTIMATORS.register("ekf", _ekf, "the extended Kalman filter", shipped=True, config_class=EkfConfig)
ESTIMATORS.register("mhe", _mhe, "the moving-horizon estimator", shipped=True, config_class=MheConfig)


def make_filter(cfg: EstimatorConfig, radius: float, track: float, timestep: float, pose: np.ndarray) -> Filter | None:
    """The filter ``cfg.type`` names, started at the first measured ``pose``, or None for ``none``.

    Args:
        cfg: The estimator's options (the class its entry names).
        radius: Nominal wheel radius [m].
        track: Nominal track width [m].
        timestep: The plant step the increments come at [s].
        pose: The first measurement [m, m, rad].

    Raises:
        PluginError: an unregistered type (the loader rejects it first).
    """
    return ESTIMATORS.resolve(cfg.type)(cfg, radius, track, timestep, pose)
