"""Experiment configs: the schema (frozen dataclasses, one options class per controller), loading and validating
TOML, typed variants, expressions, experiment names, and the generated docs/config.md."""

from nlmpc_mj.config.load import config_to_dict, load_config
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.config.variants import with_values

__all__ = ["ExperimentConfig", "config_to_dict", "load_config", "with_values"]
