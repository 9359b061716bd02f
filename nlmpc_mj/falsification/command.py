"""The work of ``nlmpc-mj falsify``: for each controller, the search, then (when it falsified) the nearest failure
and the counterexample replayed with its recording; then every output, written once everything has run."""

from __future__ import annotations

import contextlib
import os
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nlmpc_mj.errors import ConfigError
from nlmpc_mj.falsification.evaluate import evaluate, point_config
from nlmpc_mj.falsification.experiment import experiment_toml
from nlmpc_mj.falsification.nearest import DEFAULT_NEAREST_BUDGET, nearest_failure
from nlmpc_mj.falsification.optimizers import make_optimizer
from nlmpc_mj.falsification.outputs import (
    COUNTEREXAMPLE,
    NEAREST,
    RECORDING,
    ControllerReport,
    falsify_figure,
    falsify_json,
)
from nlmpc_mj.falsification.report import OneKeyMargin, falsify_markdown
from nlmpc_mj.falsification.search import DEFAULT_BUDGET, falsify
from nlmpc_mj.falsification.space import Space, search_space
from nlmpc_mj.outputs.files import write_atomic
from nlmpc_mj.robustness.runner import EXIT_INCOMPLETE
from nlmpc_mj.robustness.spec import Sweep, requirement_names


@dataclass(frozen=True)
class Settings:
    """How to search (the command's options).

    Attributes:
        optimizer: "random", "cmaes" or "tpe".
        budget: Simulations per controller to the first counterexample, at most.
        seed: The optimiser's seed.
        nearest_budget: Simulations per falsified controller for the nearest failure (0: none).
        controllers: The controllers to search, in order (default: every one of the sweep's).
        margins: One-key margins to report beside each nearest failure (:func:`.report.read_margins`).
    """

    optimizer: str = "cmaes"
    budget: int = DEFAULT_BUDGET
    seed: int = 0
    nearest_budget: int = DEFAULT_NEAREST_BUDGET
    controllers: tuple[str, ...] = ()
    margins: OneKeyMargin | None = None
    """One-key margins (a margin search's margins.json) to put beside each nearest failure in falsify.md."""


def checked(sweep: Sweep, settings: Settings) -> tuple[Space, list[str]]:
    """The box and the controllers to search, every setting checked before any simulation.

    Raises:
        ConfigError: a bad box, no requirement, a bad budget, seed, nearest budget, optimiser or controller name.
    """
    names = list(settings.controllers) or list(sweep.controllers)
    unknown = [n for n in names if n not in sweep.controllers]
    if unknown:
        raise ConfigError(
            "--controllers", "", f"no controller {unknown[0]!r} in the sweep; valid: {', '.join(sweep.controllers)}"
        )
    space = search_space(sweep, names)
    if not requirement_names(sweep):
        raise ConfigError(str(sweep.source), "requirements", "no requirement to falsify: give [requirements] or [pass]")
    if settings.budget < 1:
        raise ConfigError("--budget", "", f"must be >= 1, got {settings.budget}")
    if settings.seed < 0:
        raise ConfigError("--seed", "", f"must be >= 0, got {settings.seed}")
    if settings.nearest_budget < 0:
        raise ConfigError("--nearest-budget", "", f"must be >= 0, got {settings.nearest_budget}")
    make_optimizer(settings.optimizer, space.size, settings.seed)  # an unknown name fails here
    return space, names


def run_falsify(
    sweep: Sweep, settings: Settings, pool: Executor | Any, out: Path, command: str
) -> list[ControllerReport]:
    """Search every controller, then write falsify.json, falsify.png and each falsified controller's
    DIR/<controller>/ counterexample.toml, counterexample.rrd and nearest.toml.

    Args:
        sweep: The loaded sweep.
        settings: How to search.
        pool: The executor every simulation runs on.
        out: The output directory (checked writable by the caller; made when the first file is written).
        command: The command line, recorded in falsify.json.
    """
    space, names = checked(sweep, settings)
    reports = []
    recordings: list[tuple[Path, Path]] = []  # (partial, final): renamed once every search has run
    try:
        for controller in names:
            reports.append(_search(sweep, settings, space, controller, pool, out, recordings))
        for partial, final in recordings:
            if partial.exists():
                os.replace(partial, final)
    except BaseException:  # an interruption or an error leaves nothing behind
        for partial, final in recordings:
            partial.unlink(missing_ok=True)
            for folder in (final.parent, out):  # the folders made for it, if nothing else is there
                with contextlib.suppress(OSError):
                    folder.rmdir()
        raise
    _write(sweep, space, settings, reports, out, command)
    return reports


def _search(
    sweep: Sweep,
    settings: Settings,
    space: Space,
    controller: str,
    pool: Any,
    out: Path,
    recordings: list[tuple[Path, Path]],
) -> ControllerReport:
    """One controller's search; when it falsified, the nearest failure and the counterexample replayed with
    its recording (to a partial file, added to ``recordings``)."""
    result = falsify(sweep, controller, settings.optimizer, settings.budget, settings.seed, pool, space)
    example = result.counterexample
    if example is None:
        return ControllerReport(result)
    nearest = None
    if settings.nearest_budget > 0:
        budget, point = settings.nearest_budget, result.points[-1]
        nearest = nearest_failure(sweep, controller, space, point, example, pool, budget, settings.seed)
    folder = out / controller
    folder.mkdir(parents=True, exist_ok=True)
    partial = folder / f".{RECORDING}.tmp"
    recordings.append((partial, folder / RECORDING))
    (replay,) = evaluate(sweep, controller, [example.values], pool, [str(partial)])
    same = replay.requirements == example.requirements and replay.row.get("final_position_error") == (
        example.row.get("final_position_error")
    )
    return ControllerReport(result, nearest, same)


def _write(
    sweep: Sweep, space: Space, settings: Settings, reports: list[ControllerReport], out: Path, command: str
) -> None:
    for report in reports:
        r = report.result
        if r.counterexample is None:
            continue
        folder = out / r.controller
        found = [("counterexample", COUNTEREXAMPLE, r.counterexample)]
        if report.nearest is not None:
            found.append(("nearest failure", NEAREST, report.nearest.evaluation))
        for what, name, e in found:
            config = point_config(sweep, r.controller, e.values)
            assert not isinstance(config, ConfigError), "a point that ran has a valid config"
            header = (
                f"The {what} of {r.controller} found by: {command}\n"
                f"robustness {e.robustness} ({', '.join(f'{k} {v}' for k, v in e.requirements.items())}); "
                f"values: {e.values}\nRun it: nlmpc-mj run {name}"
            )
            title = f"{sweep.name}_{r.controller}_{name.removesuffix('.toml')}"
            text = experiment_toml(config, title, f"The {what} of {r.controller} in {sweep.name}.", header)
            write_atomic(folder / name, text.encode())
    options = {
        "optimizer": settings.optimizer,
        "seed": settings.seed,
        "budget": settings.budget,
        "nearest_budget": settings.nearest_budget,
    }
    write_atomic(out / "falsify.png", falsify_figure(sweep, reports))
    write_atomic(out / "falsify.md", falsify_markdown(sweep, space, reports, command, settings.margins).encode())
    write_atomic(out / "falsify.json", falsify_json(sweep, space, reports, options, command))


def exit_status(reports: list[ControllerReport]) -> int:
    """The falsify command's exit status: 0 if every simulation ran to a result (falsified or not), else
    :data:`~nlmpc_mj.robustness.runner.EXIT_INCOMPLETE` (3): some run raised or killed its worker twice."""
    return EXIT_INCOMPLETE if any(r.result.failed_evaluations for r in reports) else 0


def exit_message(reports: list[ControllerReport]) -> str:
    """One line for stderr on the simulations without a result ("" if none)."""
    lost = [(r.result.controller, i, e) for r in reports for i, e in r.result.failed_evaluations]
    if not lost:
        return ""
    total = sum(r.result.simulations for r in reports)
    controller, i, e = lost[0]
    return (
        f"{len(lost)} of {total} simulations have no result (failed evaluations, never counterexamples; in "
        f"falsify.json); first: {controller} simulation {i + 1}: {e.status}: {e.reason}"
    )
