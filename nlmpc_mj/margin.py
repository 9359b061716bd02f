"""Robustness margins: the largest deviation from nominal, each way, that still passes, by bisection.

Each (controller, key, direction) search is one task for the executor; inside it the trials run in
sequence. The search assumes the pass region around nominal is an interval. It checks the nominal
value and the range end first: a search that passes at the end is reported as "> range".
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any

from nlmpc_mj.sweep import run_trial
from nlmpc_mj.sweep_config import Sweep, Trial, _literal, linked


@dataclass(frozen=True)
class Margin:
    """One search's outcome.

    Attributes:
        controller, key, direction: What was searched ("+" towards high, "-" towards low).
        margin: Largest passing deviation from nominal found (lower bound, within resolution).
        beyond_range: The range end itself passed.
        fails_at_nominal: Nominal did not pass (margin 0).
        evaluations: Trials run.
    """

    controller: str
    key: str
    direction: str
    margin: float
    beyond_range: bool
    fails_at_nominal: bool
    evaluations: int
    first_failure: str = ""


def search(
    base: str,
    common: list[str],
    key: str,
    nominal: float,
    end: float,
    resolution: float,
    bound: float,
    seed: int,
    controller: str,
    direction: str,
) -> dict[str, Any]:
    """Bisect between nominal (passing) and ``end``; returns a Margin as a dict (plain data)."""
    evaluations = 0

    def passes(value: float) -> tuple[bool, str]:
        nonlocal evaluations
        evaluations += 1
        trial = {"index": evaluations, "controller": controller, "level": "margin", "seed": seed, "params": {}}
        settings = [f"{k}={_literal(float(value))}" for k in linked(key)]
        row = run_trial(base, [*common, *settings, f"seed={seed}"], trial, bound, None)
        reason = row.get("failure_reason") or row.get("error") or f"final error {row.get('final_position_error')}"
        return bool(row.get("passed")), str(reason)

    ok, reason = passes(nominal)
    if not ok:
        return _asdict(Margin(controller, key, direction, 0.0, False, True, evaluations, reason))
    ok, reason = passes(end)
    if ok:
        return _asdict(Margin(controller, key, direction, abs(end - nominal), True, False, evaluations))
    good, bad, first = nominal, end, reason
    while abs(bad - good) > resolution:
        mid = 0.5 * (good + bad)
        ok, reason = passes(mid)
        if ok:
            good = mid
        else:
            bad, first = mid, reason
    return _asdict(Margin(controller, key, direction, abs(good - nominal), False, False, evaluations, first))


def _asdict(m: Margin) -> dict[str, Any]:
    return dict(m.__dict__)


def run_margins(sweep: Sweep, pool) -> list[Margin]:
    """Every (controller, margin key, direction) search, in parallel on ``pool``."""
    futures = []
    for controller in sweep.controllers:
        # the [set] and controller overrides; each search sets the key and the seed itself
        common = [o for o in Trial(0, controller, "", {}, sweep.seed).overrides(sweep) if not o.startswith("seed=")]
        for key, spec in sweep.margin.items():
            for direction, end in (("-", spec.low), ("+", spec.high)):
                if end == spec.nominal:
                    continue
                futures.append(
                    pool.submit(
                        search,
                        str(sweep.base),
                        common,
                        key,
                        spec.nominal,
                        end,
                        spec.resolution,
                        sweep.criterion.final_position_error,
                        sweep.seed,
                        controller,
                        direction,
                    )
                )
    return [Margin(**f.result()) for f in futures]


def margins_markdown(sweep: Sweep, margins: list[Margin], command: str) -> str:
    """margins.md: one row per controller and key, the margin each way."""
    lines = [
        f"# Robustness margins: {sweep.name}",
        "",
        f"Produced by `{command}`. For each key, the largest deviation from nominal that still passes (completes with "
        f"final position error <= {sweep.criterion.final_position_error} m), searched by bisection to the stated "
        "resolution, one seed. '> range' means the end of the search range still passes.",
        "",
        "| key | nominal | resolution | controller | below nominal | above nominal |",
        "|---|---|---|---|---|---|",
    ]
    for key, spec in sweep.margin.items():
        for controller in sweep.controllers:
            cells = {}
            for d in ("-", "+"):
                found = [m for m in margins if m.controller == controller and m.key == key and m.direction == d]
                cells[d] = _cell(found[0], spec) if found else "n/a"
            lines.append(
                f"| {key} | {spec.nominal:g} | {spec.resolution:g} | {controller} | {cells['-']} | {cells['+']} |"
            )
    return "\n".join(lines) + "\n"


def _cell(m: Margin, spec) -> str:
    if m.fails_at_nominal:
        return "fails at nominal"
    sign = -1 if m.direction == "-" else 1
    value = spec.nominal + sign * m.margin
    if m.beyond_range:
        return f"> range ({value:g})"
    return f"{m.margin:.3g} (to {value:.4g})"


def margins_figure(sweep: Sweep, margins: list[Margin]) -> bytes:
    """A bar chart: per key, each controller's margin below (left) and above (right) nominal, as a
    fraction of the search range on that side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    keys = list(sweep.margin)
    controllers = list(sweep.controllers)
    fig, ax = plt.subplots(figsize=(10, 0.6 * len(keys) * len(controllers) + 1.5), layout="constrained")
    height = 0.8 / max(len(controllers), 1)
    for j, controller in enumerate(controllers):
        for d, sign in (("-", -1), ("+", 1)):
            values, ys = [], []
            for i, key in enumerate(keys):
                spec = sweep.margin[key]
                side = abs((spec.low if d == "-" else spec.high) - spec.nominal)
                found = [m for m in margins if m.controller == controller and m.key == key and m.direction == d]
                if found and side > 0:
                    values.append(sign * found[0].margin / side)
                    ys.append(i + j * height)
            ax.barh(ys, values, height=height, color=f"C{j}", label=controller if d == "+" else None)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(np.arange(len(keys)) + 0.4 - height / 2, [k.rsplit(".", 1)[-1] for k in keys])
    ax.set_xlim(-1.05, 1.05)
    ax.set_xlabel("margin as a fraction of the search range (left: below nominal, right: above; 1 = > range)")
    ax.legend(fontsize=8)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return buffer.getvalue()
