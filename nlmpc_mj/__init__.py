"""nlmpc-mj: does a kinematic-model NLMPC survive a physical robot? A validation harness.

The pieces a user composes (docs/plugins.md): :func:`load_config` reads an experiment,
:func:`with_values` makes a typed variant of it, :func:`run_experiment` runs it; or build a reference, a
controller (any object with ``dt`` and ``compute``, the :class:`Controller` Protocol) and a plant yourself
and join them with :func:`simulate`.
"""

from nlmpc_mj.config.experiments import list_experiments
from nlmpc_mj.config.load import load_config
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.config.variants import with_values
from nlmpc_mj.controllers import CONTROLLERS, Controller, SolveRecord, make_controller
from nlmpc_mj.errors import ConfigError, NlmpcMjError
from nlmpc_mj.loggers import Logger, NullLogger
from nlmpc_mj.loop import run_experiment, simulate
from nlmpc_mj.outputs.files import write_outputs
from nlmpc_mj.plants import PLANTS, Plant, make_plant
from nlmpc_mj.references import REFERENCES, Reference, make_reference
from nlmpc_mj.registry import PluginError, Registry
from nlmpc_mj.result import Result

__all__ = [
    "CONTROLLERS",
    "PLANTS",
    "REFERENCES",
    "ConfigError",
    "Controller",
    "ExperimentConfig",
    "Logger",
    "NlmpcMjError",
    "NullLogger",
    "Plant",
    "PluginError",
    "Reference",
    "Registry",
    "Result",
    "SolveRecord",
    "list_experiments",
    "load_config",
    "make_controller",
    "make_plant",
    "make_reference",
    "run_experiment",
    "simulate",
    "with_values",
    "write_outputs",
]
