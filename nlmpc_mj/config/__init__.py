"""Experiment configs: the schema (frozen dataclasses), loading and validating TOML, expressions, names."""

from nlmpc_mj.config.load import config_to_dict, load_config
from nlmpc_mj.config.schema import ExperimentConfig

__all__ = ["ExperimentConfig", "config_to_dict", "load_config"]
