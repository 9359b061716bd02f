"""nlmpc-mj: does a kinematic-model NLMPC survive a physical robot? A validation harness."""

from nlmpc_mj.config.experiments import list_experiments
from nlmpc_mj.config.load import load_config
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.errors import ConfigError, NlmpcMjError
from nlmpc_mj.loop import run_experiment
from nlmpc_mj.outputs.files import write_outputs
from nlmpc_mj.result import Result

__all__ = [
    "ConfigError",
    "ExperimentConfig",
    "NlmpcMjError",
    "Result",
    "list_experiments",
    "load_config",
    "run_experiment",
    "write_outputs",
]
