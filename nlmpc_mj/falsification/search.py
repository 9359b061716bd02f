"""The search loop: ask the optimiser for a generation, simulate it in parallel on the pool, tell it the
robustness, until the first counterexample or the budget.

The objective is the minimum robustness over the requirements; a point falsifies when it is negative. The
generation's points are counted in the order the optimiser gave them, so the count to the first
counterexample is the same on any number of workers; the points after it in its generation ran, but are not
counted or reported. A failed evaluation (the run raised, its config was invalid, or its worker died twice) is
never a counterexample: it is recorded with its reason, and the optimiser is told a penalty instead, the
highest robustness seen so far (:func:`penalised`), so that it moves away from there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from nlmpc_mj.errors import ConfigError
from nlmpc_mj.falsification.evaluate import Evaluation, evaluate
from nlmpc_mj.falsification.optimizers import make_optimizer
from nlmpc_mj.falsification.space import Space, search_space
from nlmpc_mj.robustness.spec import Sweep

DEFAULT_BUDGET = 200
"""Simulations a search may run per controller before it gives up (``--budget``)."""
PENALTY_BEFORE_ANY = 1.0
"""What the optimiser is told for a failed evaluation before any point has a robustness."""
LARGEST_TOLD = 1e9
"""Robustness beyond +-this is told as +-this (optimisers need finite values)."""


@dataclass(frozen=True)
class FalsifyResult:
    """What a search found for one controller.

    Attributes:
        controller, optimizer, seed, budget: What was searched, how.
        falsified: A counterexample was found.
        simulations: Simulations to the first counterexample (counting it), or the budget if none was found.
        history: Every counted simulation, in order (``len(history) == simulations``).
        points: Each simulation's point in the unit box, in order.
    """

    controller: str
    optimizer: str
    seed: int
    budget: int
    falsified: bool
    simulations: int
    history: tuple[Evaluation, ...]
    points: tuple[tuple[float, ...], ...]

    @property
    def counterexample(self) -> Evaluation | None:
        """The first point that falsified (the last simulation), or None."""
        return self.history[-1] if self.falsified else None

    @property
    def best_index(self) -> int | None:
        """The index of the simulation with the lowest robustness (the first of equals), or None if every
        simulation was a failed evaluation."""
        scored = [(e.robustness, i) for i, e in enumerate(self.history) if e.robustness is not None]
        return min(scored)[1] if scored else None

    @property
    def best(self) -> Evaluation | None:
        """The simulation with the lowest robustness (the counterexample when one was found)."""
        i = self.best_index
        return None if i is None else self.history[i]

    @property
    def lowest(self) -> list[float]:
        """The lowest robustness after each simulation (nan until one has a robustness)."""
        out, low = [], math.nan
        for e in self.history:
            if e.robustness is not None and not (e.robustness >= low):
                low = e.robustness
            out.append(low)
        return out

    @property
    def failed_evaluations(self) -> list[tuple[int, Evaluation]]:
        """(index, evaluation) of each simulation without a result."""
        return [(i, e) for i, e in enumerate(self.history) if e.failed]


def falsify(
    sweep: Sweep,
    controller: str,
    optimizer: str,
    budget: int,
    seed: int,
    pool: Executor | Any,
    space: Space | None = None,
) -> FalsifyResult:
    """Search ``sweep``'s box for a point where ``controller`` violates a requirement.

    Args:
        sweep: A loaded sweep (:func:`~nlmpc_mj.robustness.spec.load_sweep`) with a box (:func:`search_space`).
        controller: A name of its [controllers].
        optimizer: "random", "cmaes" or "tpe" (:data:`~nlmpc_mj.falsification.optimizers.OPTIMIZERS`).
        budget: The most simulations to run, >= 1.
        seed: The optimiser's seed (the simulations' seed is the sweep's: :func:`~.evaluate.simulation_seed`).
        pool: An executor (:func:`~nlmpc_mj.robustness.runner.executor`); each generation runs on it in parallel.
        space: The box (default: :func:`search_space` of the sweep).

    Returns:
        The :class:`FalsifyResult`; its ``simulations`` is the count to the first counterexample (or the
        budget), the same for a seed on any pool.

    Raises:
        ConfigError: a budget below 1, an unknown optimiser or controller, a sweep without a valid box.
    """
    if budget < 1:
        raise ConfigError("--budget", "", f"must be >= 1, got {budget}")
    if controller not in sweep.controllers:
        raise ConfigError(
            str(sweep.source), "controllers", f"no controller {controller!r}; valid: {', '.join(sweep.controllers)}"
        )
    space = search_space(sweep, [controller]) if space is None else space
    opt = make_optimizer(optimizer, space.size, seed)
    history: list[Evaluation] = []
    points: list[tuple[float, ...]] = []
    falsified = False
    while len(history) < budget and not falsified:
        asked = opt.ask()
        generation = asked[: budget - len(history)]
        evaluations = evaluate(sweep, controller, [space.values(x) for x in generation], pool)
        for x, e in zip(generation, evaluations, strict=True):
            history.append(e)
            points.append(tuple(float(v) for v in x))
            if e.falsifies:
                falsified = True
                break
        if not falsified and len(history) < budget:
            opt.tell(asked, penalised(evaluations, history))
    return FalsifyResult(controller, optimizer, seed, budget, falsified, len(history), tuple(history), tuple(points))


def penalised(generation: Sequence[Evaluation], history: Sequence[Evaluation]) -> list[float]:
    """What the optimiser is told for a generation: each robustness (clipped to +-:data:`LARGEST_TOLD`), and
    for a failed evaluation the highest robustness in ``history`` (the least falsifying point seen), or
    :data:`PENALTY_BEFORE_ANY` before any."""
    seen = [e.robustness for e in history if e.robustness is not None]
    penalty = max(seen) if seen else PENALTY_BEFORE_ANY
    told = [penalty if e.robustness is None else e.robustness for e in generation]
    return [float(np.clip(v, -LARGEST_TOLD, LARGEST_TOLD)) for v in told]
