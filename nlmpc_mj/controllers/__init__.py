"""Controllers: the NLMPC, the successively linearised MPC, the paper's feedback laws, and plug-ins.

Each is built by a factory ``factory(config, reference, **params) -> Controller`` looked up in
:data:`CONTROLLERS` by ``controller.type``: a shipped name, an installed package's entry point (group
``nlmpc_mj.controllers``) or a ``module:attr`` plug-in (docs/plugins.md). Each shipped entry names its
options class (:mod:`nlmpc_mj.config.options`), which ``[controller]`` is read into.
"""

from __future__ import annotations

import numbers
import typing
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from nlmpc_mj.config.options import thaw
from nlmpc_mj.config.origin import Origin
from nlmpc_mj.config.plugins import params_schema
from nlmpc_mj.config.schema import (
    AstolfiConfig,
    ControllerConfig,
    ControllerOptions,
    ExperimentConfig,
    LinearisedConfig,
    PluginConfig,
    SamsonConfig,
)
from nlmpc_mj.controllers.base import Controller, SolveRecord
from nlmpc_mj.errors import ConfigError
from nlmpc_mj.references import Reference, Setpoint
from nlmpc_mj.registry import PluginError, Registry, one_line

O = TypeVar("O", bound=ControllerOptions)

__all__ = [
    "CONTROLLERS",
    "ConfigError",
    "Controller",
    "ControllerFactory",
    "SolveRecord",
    "make_controller",
    "options",
]

ControllerFactory = Callable[..., Controller]
"""``factory(config: ExperimentConfig, reference: Reference, **params) -> Controller``."""

CONTROLLERS: Registry[ControllerFactory] = Registry("controller.type", "nlmpc_mj.controllers")
"""The controllers a config can name."""


def options(cfg: ExperimentConfig, cls: type[O]) -> O:
    """``cfg.controller`` as the options class ``cls`` its entry names (the loader guarantees it).

    Raises:
        TypeError: a config built by hand with another controller's options.
    """
    if not isinstance(cfg.controller, cls):
        raise TypeError(
            f"controller.type {cfg.controller.type!r} needs {cls.__name__}, got {type(cfg.controller).__name__}"
        )
    return cfg.controller


def _nlmpc(cfg: ExperimentConfig, reference: Reference) -> Controller:
    from nlmpc_mj.controllers.nlmpc import Nlmpc

    # With estimated parameters the prediction model takes the estimated input map (the loop sets it).
    ctrl = options(cfg, ControllerConfig)
    return Nlmpc(ctrl, reference, np.array(cfg.initial_input), adaptive=bool(cfg.estimator.estimate))


def _linearised(cfg: ExperimentConfig, reference: Reference) -> Controller:
    from nlmpc_mj.controllers.linearised import LinearisedMpc

    return LinearisedMpc(options(cfg, LinearisedConfig), reference, np.array(cfg.initial_input))


def _setpoint(reference: Reference, name: str) -> Setpoint:
    if not isinstance(reference, Setpoint):  # the loader rejects this; a guard for API users
        raise ValueError(f"{name} stabilises a setpoint only")
    return reference


def _samson(cfg: ExperimentConfig, reference: Reference) -> Controller:
    from nlmpc_mj.controllers.feedback import Samson

    return Samson(options(cfg, SamsonConfig), _setpoint(reference, "samson"))


def _astolfi(cfg: ExperimentConfig, reference: Reference) -> Controller:
    from nlmpc_mj.controllers.feedback import Astolfi

    return Astolfi(options(cfg, AstolfiConfig), _setpoint(reference, "astolfi"))


CONTROLLERS.register("nlmpc", _nlmpc, "the paper's nonlinear MPC", shipped=True, config_class=ControllerConfig)
CONTROLLERS.register(
    "linearised", _linearised, "the successively linearised MPC", shipped=True, config_class=LinearisedConfig
)
CONTROLLERS.register(
    "samson", _samson, "Samson's time-varying feedback (setpoints)", shipped=True, config_class=SamsonConfig
)
CONTROLLERS.register(
    "astolfi", _astolfi, "Astolfi's discontinuous feedback (setpoints)", shipped=True, config_class=AstolfiConfig
)


def make_controller(cfg: ExperimentConfig, reference: Reference) -> Controller:
    """Build the controller a config names, bound to its reference: once per run (the loader only checks a
    plug-in's params; what needs the built object is checked here).

    Raises:
        ConfigError: a plug-in that does not load, rejects its config (raises while it is built: its message
            in one line), or returns no controller (no ``compute``, or a ``dt`` other than controller.dt);
            against the file or the ``--set`` that gave the key.
    """
    ctrl = cfg.controller
    if not isinstance(ctrl, PluginConfig) and CONTROLLERS.entry(ctrl.type).shipped:
        return CONTROLLERS.resolve(ctrl.type)(cfg, reference)
    origin = Origin(cfg.provenance)
    search = ctrl.plugin_path if isinstance(ctrl, PluginConfig) else ()
    try:
        factory = CONTROLLERS.resolve(ctrl.type, search)
    except PluginError as exc:
        raise origin.error("controller.type", str(exc)) from None
    params = ctrl.params if isinstance(ctrl, PluginConfig) else {}
    key = "controller.params" if params else "controller.type"
    # the callable the loader checked the params against (an entry point's object, not its lazy factory)
    if params and not params_schema(CONTROLLERS.target(ctrl.type, search)).declared:
        params = thaw(params)  # today's contract: the keywords as TOML gives them (lists, dicts), not frozen
    try:
        built = factory(cfg, reference, **params)
    except TypeError as exc:  # e.g. a keyword its signature hides behind **kwargs: the callable's own message
        raise origin.error(key, f"{ctrl.type}(config, reference, **params): {one_line(exc)}") from None
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # the user's constructor rejected this config (a value of its params, most often)
        raise origin.error(key, f"{ctrl.type}(config, reference, **params) raised {one_line(exc)}") from None
    problem = _contract_problem(built, ctrl.type, ctrl.dt)
    if problem is not None:
        raise origin.error(*problem)
    return typing.cast(Controller, built)


def _contract_problem(built: Any, name: str, dt: float) -> tuple[str, str] | None:
    """The key to blame and the problem, if ``built`` breaks the controller contract."""
    compute = getattr(built, "compute", None)
    if not callable(compute):
        return "controller.type", f"{name} returned a {type(built).__name__} without a compute(t, state) method"
    own = getattr(built, "dt", None)
    if isinstance(own, bool) or not isinstance(own, numbers.Real):
        return "controller.type", f"{name} returned a {type(built).__name__} without a numeric dt [s]"
    if abs(float(own) - dt) > 1e-9 * max(1.0, dt):
        return "controller.dt", f"{name} returned a controller with dt {own} s, not controller.dt ({dt} s)"
    return None
