"""``--set KEY=VALUE`` overrides: a dotted key and a TOML literal, applied to a parsed file."""

from __future__ import annotations

import tomllib
from typing import Any

from nlmpc_mj.errors import ConfigError

__all__ = ["apply_override", "parse_override"]


def parse_override(item: str) -> tuple[str, Any]:
    """The dotted key and the value of ``KEY=VALUE`` (VALUE a TOML literal, or a bare word taken as a string).

    Raises:
        ConfigError: not KEY=VALUE, or a key with an empty part.
    """
    key, sep, literal = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("--set", item, "expected KEY=VALUE, e.g. controller.dt=0.1", override=item)
    if not all(part.strip() for part in key.split(".")):
        raise ConfigError("--set", key, "expected a dotted key, e.g. controller.dt, with no empty part", override=item)
    try:
        value = tomllib.loads(f"v = {literal.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        # A bare word is taken as a string, so that --set controller.solver=sqp works.
        value = literal.strip()
    return key, value


def apply_override(raw: dict[str, Any], item: str) -> None:
    """Set a dotted key in a raw config dict from ``KEY=VALUE`` (VALUE is a TOML literal)."""
    key, value = parse_override(item)
    set_dotted(raw, key, value, item)


def set_dotted(raw: dict[str, Any], key: str, value: Any, item: str | None = None) -> None:
    """Set ``raw[a][b]... = value`` for the dotted key ``a.b...``, creating the tables on the way.

    Raises:
        ConfigError: a part of the key is not a table (against the override ``item``, if given).
    """
    node = raw
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            where = ".".join(parts[: i + 1])
            raise ConfigError(
                "--set" if item else "", where, f"'{part}' is not a table, so {key} cannot be set", override=item
            )
        node = child
    node[parts[-1]] = value
