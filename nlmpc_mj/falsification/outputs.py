"""What ``nlmpc-mj falsify`` writes: falsify.json, per falsified controller its counterexample and nearest
failure as runnable experiments with the counterexample's recording, and falsify.png (the lowest robustness
against simulations). Each file is written atomically (a temporary file and a rename)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nlmpc_mj.falsification.evaluate import Evaluation, simulation_seed
from nlmpc_mj.falsification.nearest import Nearest
from nlmpc_mj.falsification.search import FalsifyResult
from nlmpc_mj.falsification.space import Space
from nlmpc_mj.robustness.spec import Sweep, requirement_names

COUNTEREXAMPLE = "counterexample.toml"
RECORDING = "counterexample.rrd"
NEAREST = "nearest.toml"
"""The per-controller files, in DIR/<controller>/."""


@dataclass(frozen=True)
class ControllerReport:
    """One controller's search, as written.

    Attributes:
        result: The search.
        nearest: The nearest failure (None when not falsified, or with a nearest budget of 0).
        replayed: The counterexample's replay (its recording's run) gave the same robustness and final error,
            bit for bit (None when not falsified).
    """

    result: FalsifyResult
    nearest: Nearest | None = None
    replayed: bool | None = None


def falsify_json(
    sweep: Sweep, space: Space, reports: list[ControllerReport], settings: dict[str, Any], command: str
) -> bytes:
    """falsify.json: the search's settings and box, and per controller what it found (paths relative to DIR).

    A robustness that is not finite is written as a string ("-inf": a run that did not complete, under the
    pass rule).
    """
    data = {
        "command": command,
        "sweep": sweep.name,
        **settings,
        "simulation_seed": simulation_seed(sweep),
        "requirements": requirement_names(sweep),
        "space": {
            "origin": space.origin,
            **({"normal_std": space.normal_std} if space.origin == "montecarlo" else {}),
            "dimensions": [
                {
                    "name": d.name,
                    "low": d.low,
                    "high": d.high,
                    "nominal": d.nominal,
                    "nominal_source": d.nominal_source,
                }
                for d in space.dimensions
            ],
        },
        "controllers": {r.result.controller: _controller(r) for r in reports},
    }
    return (json.dumps(data, indent=1) + "\n").encode()


def _controller(report: ControllerReport) -> dict[str, Any]:
    r = report.result
    folder = Path(r.controller)
    best = r.best
    n = report.nearest
    return {
        "falsified": r.falsified,
        "simulations": r.simulations,
        "best": None if best is None else {"simulation": (r.best_index or 0) + 1, **_evaluation(best)},
        "counterexample": str(folder / COUNTEREXAMPLE) if r.falsified else None,
        "recording": str(folder / RECORDING) if r.falsified else None,
        "replayed": report.replayed,
        "nearest": None
        if n is None
        else {
            **_evaluation(n.evaluation),
            "distance": n.distance,
            "offsets": n.offsets,
            "bracket": n.bracket,
            "simulations": n.simulations,
            "experiment": str(folder / NEAREST),
        },
        "failed_evaluations": [
            {"simulation": i + 1, "values": e.values, "status": e.status, "reason": e.reason}
            for i, e in r.failed_evaluations
        ],
        "robustness": [_number(e.robustness) for e in r.history],
    }


def _evaluation(e: Evaluation) -> dict[str, Any]:
    return {
        "values": e.values,
        "robustness": _number(e.robustness),
        "requirements": {k: _number(v) for k, v in e.requirements.items()},
        "status": e.status,
        "reason": e.reason,
    }


def _number(value: float | None) -> float | str | None:
    return value if value is None or math.isfinite(value) else str(value)


def falsify_figure(sweep: Sweep, reports: list[ControllerReport]) -> bytes:
    """The lowest robustness found against simulations, one curve per controller; a cross at each
    counterexample (at the axis' foot when its robustness is -inf)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from nlmpc_mj.outputs.figure import png_bytes

    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    finite = [v for r in reports for v in r.result.lowest if math.isfinite(v)]
    foot = min([0.0, *finite]) - 0.1 * (max([0.0, *finite]) - min([0.0, *finite]) or 1.0)
    for j, report in enumerate(reports):
        r = report.result
        lowest = np.array([v if math.isfinite(v) else (foot if v < 0 else np.nan) for v in r.lowest])
        x = np.arange(1, len(lowest) + 1)
        label = f"{r.controller} ({r.simulations} simulation{'' if r.simulations == 1 else 's'})"
        ax.step(x, lowest, where="post", color=f"C{j}", label=label)
        if r.falsified:
            ax.plot([x[-1]], [lowest[-1]], "x", color=f"C{j}", ms=10, mew=2)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("simulations")
    ax.set_ylabel("lowest robustness so far (min over requirements)")
    optimizer = reports[0].result.optimizer if reports else ""
    ax.set_title(f"{sweep.name}: {optimizer}\nbelow 0 a requirement is violated (x: the first counterexample)")
    ax.legend(fontsize=8)
    return png_bytes(fig)
