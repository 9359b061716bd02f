"""A point of a search as a runnable experiment: its typed config written back to TOML, every resolved value
given, so that ``nlmpc-mj run`` on the file builds an equal config and reproduces the run bit for bit."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from nlmpc_mj.config.load import config_to_dict
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.robustness.spec import toml_literal


def experiment_toml(config: ExperimentConfig, name: str, description: str, header: str = "") -> str:
    """``config``, renamed, as the text of an experiment file.

    Values the config leaves unset (None: a default that follows from elsewhere, e.g. the robot's own wheel
    friction) are left out, as a file leaves them out; every other resolved value is written, so the file does
    not depend on defaults that may change.

    Args:
        config: A typed config (a search's point: :func:`~nlmpc_mj.falsification.evaluate.point_config`).
        name, description: The experiment's.
        header: Comment lines to start the file with (without their ``#``).
    """
    data = config_to_dict(dataclasses.replace(config, name=name, description=description))
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += _table(data, "")
    return "\n".join(lines).strip("\n") + "\n"


def _table(data: Mapping[str, Any], prefix: str) -> list[str]:
    """A table's lines: its values, then its sub-tables as [prefix.name] sections."""
    lines = [
        f"{_key(k)} = {toml_literal(_set(v))}" for k, v in data.items() if v is not None and not isinstance(v, dict)
    ]
    for k, v in data.items():
        if isinstance(v, dict):
            name = f"{prefix}.{_key(k)}" if prefix else _key(k)
            lines += ["", f"[{name}]", *_table({kk: vv for kk, vv in v.items()}, name)]
    return lines


def _set(value: Any) -> Any:
    """``value`` without the unset (None) members of its inline tables, which TOML cannot write."""
    if isinstance(value, dict):
        return {k: _set(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_set(v) for v in value]
    return value


def _key(key: str) -> str:
    """A bare TOML key if it is one, else quoted."""
    bare = key.replace("_", "").replace("-", "").isalnum() and key.isascii()
    return key if bare else toml_literal(key)
