"""falsify.md: what the search found, per controller, and the nearest failure beside the one-key margins.

The nearest failure (:mod:`.nearest`) is a margin over every searched key together; a margin search
(``nlmpc-mj margin``) moves one key at a time. Given the ``margins.json`` of a margin search of the same keys
(``--margins FILE``), the table puts, for each key, the nearest failure's offset from nominal beside that key's
one-key margin in the direction of the offset, both in units of the key's search range: a joint failure well
inside every one-key margin is a combination of small mismatches that breaks the controller.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from nlmpc_mj.errors import ConfigError
from nlmpc_mj.falsification.outputs import ControllerReport
from nlmpc_mj.falsification.space import Space
from nlmpc_mj.robustness.spec import Sweep, requirement_names

__all__ = ["OneKeyMargin", "falsify_markdown", "read_margins"]

OneKeyMargin = dict[tuple[str, str, str], tuple[float, bool]]
"""(controller, key, direction "-" or "+") -> (the margin in the key's unit, whether it is the range's end)."""


def read_margins(path: Path) -> OneKeyMargin:
    """A margin search's margins.json (``nlmpc-mj margin``), by controller, key and direction.

    Raises:
        ConfigError: the file is missing, not JSON, or not a margins.json (one line, naming it).
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("--margins", "", f"file not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError("--margins", "", f"{path}: not a margins.json ({type(exc).__name__})") from None
    fields = ("controller", "key", "direction", "margin", "beyond_range")
    if not isinstance(data, list) or not all(isinstance(m, dict) and all(f in m for f in fields) for m in data):
        raise ConfigError("--margins", "", f"{path}: not a margins.json (a list of margins from 'nlmpc-mj margin')")
    return {(m["controller"], m["key"], m["direction"]): (float(m["margin"]), bool(m["beyond_range"])) for m in data}


def falsify_markdown(
    sweep: Sweep, space: Space, reports: list[ControllerReport], command: str, margins: OneKeyMargin | None = None
) -> str:
    """falsify.md's text: the settings, a row per controller, and each nearest failure's offsets per key (beside
    the one-key margins, when given)."""
    lines = [
        f"# Falsification: {sweep.name}",
        "",
        f"Produced by `{command}`. Requirements: {', '.join(f'`{n}`' for n in requirement_names(sweep))}; the "
        f"objective is their least robustness. The box ({space.origin}) has {space.size} "
        f"dimension{'' if space.size == 1 else 's'}.",
        "",
        "| controller | falsified | simulations | lowest robustness | nearest failure: distance [range units] |",
        "|---|---|---|---|---|",
    ]
    for report in reports:
        r = report.result
        best = "n/a" if r.best is None or r.best.robustness is None else f"{r.best.robustness:.4g}"
        near = "n/a" if report.nearest is None else f"{report.nearest.distance:.3g}"
        found = "yes" if r.falsified else "no"
        lines.append(f"| {r.controller} | {found} | {r.simulations} | {best} | {near} |")
    for report in reports:
        n = report.nearest
        if n is None:
            continue
        controller = report.result.controller
        lines += [
            "",
            f"## {controller}: the nearest failure",
            "",
            f"Distance {n.distance:.3g} in range units (the Euclidean norm of the offsets below), robustness "
            f"{_g(n.evaluation.robustness)}; as an experiment: `{controller}/nearest.toml`."
            + (
                " The one-key margin is the margin search's, in the direction of the offset, in the same range "
                "units ('> range': the key's own range end still passes)."
                if margins is not None
                else ""
            ),
            "",
            "| dimension | nominal | nearest failure | offset [range units] |"
            + (" one-key margin |" if margins else ""),
            "|---|---|---|---|" + ("---|" if margins else ""),
        ]
        values = _flat(n.evaluation.values)
        for d in space.dimensions:
            offset = n.offsets[d.name]
            row = f"| `{d.name}` | {d.nominal:.4g} | {values.get(d.name, math.nan):.4g} | {offset:+.3f} |"
            if margins is not None:
                row += f" {_one_key(margins, controller, d.key, d.index, offset, d.high - d.low)} |"
            lines.append(row)
    return "\n".join(lines) + "\n"


def _flat(values: dict[str, Any]) -> dict[str, float]:
    """A point's values by dimension name (``key[i]`` for a list key's components)."""
    out: dict[str, float] = {}
    for key, value in values.items():
        if isinstance(value, list | tuple):
            out.update({f"{key}[{i}]": float(v) for i, v in enumerate(value)})
        else:
            out[key] = float(value)
    return out


def _one_key(margins: OneKeyMargin, controller: str, key: str, index: int | None, offset: float, width: float) -> str:
    """The one-key margin of ``key`` in the offset's direction, in range units; "n/a" where the margin search has
    none (another key, a list key's component)."""
    if index is not None:
        return "n/a"
    found = margins.get((controller, key, "+" if offset >= 0 else "-"))
    if found is None:
        return "n/a"
    margin, beyond = found
    return f"{'> ' if beyond else ''}{margin / width:.3f}"


def _g(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4g}"
