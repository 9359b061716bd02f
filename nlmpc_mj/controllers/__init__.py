"""Controllers: the NLMPC, the successively linearised MPC, and the paper's feedback laws."""

from __future__ import annotations

import numpy as np

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers.base import Controller, SolveRecord
from nlmpc_mj.references import Reference, Setpoint

__all__ = ["Controller", "SolveRecord", "make_controller"]


def make_controller(cfg: ExperimentConfig, reference: Reference) -> Controller:
    """Build the controller a config names, bound to its reference."""
    ctrl = cfg.controller
    if ctrl.type == "nlmpc":
        from nlmpc_mj.controllers.nlmpc import Nlmpc

        return Nlmpc(ctrl, reference, np.array(cfg.initial_input))
    if ctrl.type == "linearised":
        from nlmpc_mj.controllers.linearised import LinearisedMpc

        return LinearisedMpc(ctrl, reference, np.array(cfg.initial_input))
    if not isinstance(reference, Setpoint):  # config_load rejects this; a guard for API users
        raise ValueError(f"{ctrl.type} stabilises a setpoint only")
    from nlmpc_mj.controllers.feedback import Astolfi, Samson

    cls = Samson if ctrl.type == "samson" else Astolfi
    return cls(ctrl, reference)
