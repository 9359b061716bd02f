"""The nearest failure: after a counterexample, the failing point closest to nominal, in units of each key's
range (a margin over every key together: the smallest joint deviation that breaks the controller).

Two phases, each round a batch of :data:`BATCH` points simulated in parallel, within a budget of simulations:

1. **The segment.** From the point of the box closest to nominal (nominal itself when it is inside) to the
   counterexample, k-section: each round evaluates :data:`BATCH` evenly spaced points of the bracket (the
   first round its start too) and keeps the first failing one and the point before it, until the bracket is
   at most :data:`RESOLUTION` long (in range units). Its failing end is the first estimate.
2. **Around it.** A local search that shrinks the distance while staying failing: each round, candidates at
   a distance (1 - eta) r from nominal (r: the current failure's), in directions drawn around the current
   one (a Gaussian of scale sigma added to its unit vector); the closest failing candidate is taken (eta then
   grows by half, to at most 0.5), else eta halves, and once eta r is below the resolution, sigma halves and
   eta starts again. It stops at sigma below :data:`SIGMA_MIN` or at the budget.

It is a local search: it finds the nearest failure of the failing region the counterexample lies in, near
where the segment crosses into it, not a failing region elsewhere in the box. A point fails when it falsifies
(a failed evaluation does not). With a single key, phase 1 is a bisection from nominal, as ``nlmpc-mj margin``
is, and phase 2 can only step along the same line.
"""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from nlmpc_mj.falsification.evaluate import Evaluation, evaluate
from nlmpc_mj.falsification.space import Space
from nlmpc_mj.robustness.spec import Sweep

DEFAULT_NEAREST_BUDGET = 100
"""Simulations the nearest-failure search may run per controller (``--nearest-budget``)."""
BATCH = 4
"""Points per round (simulated in parallel), whatever the number of workers."""
RESOLUTION = 0.01
"""The segment's final bracket length, and the smallest radial step of phase 2, in range units."""
ETA0 = 0.1
"""Phase 2's initial radial step: a tenth of the current distance."""
SIGMA0 = 0.5
"""Phase 2's initial scale of the directions drawn around the current one (unit vectors)."""
SIGMA_MIN = 0.02
"""Phase 2 stops when its scale of directions falls below this."""


@dataclass(frozen=True)
class Nearest:
    """The nearest failure found.

    Attributes:
        point: Its unit coordinates.
        evaluation: Its simulation.
        distance: Its Euclidean distance from nominal, in range units.
        offsets: Per dimension, (value - nominal) / (high - low).
        simulations: Simulations the search ran (the counterexample's not counted).
        bracket: The segment's last passing point's distance from nominal, in range units (the failure
            boundary along the segment lies between it and the failing end's), or None when the segment's
            start fails.
    """

    point: tuple[float, ...]
    evaluation: Evaluation
    distance: float
    offsets: dict[str, float]
    simulations: int
    bracket: float | None


def nearest_failure(
    sweep: Sweep,
    controller: str,
    space: Space,
    counterexample: Any,
    evaluation: Evaluation,
    pool: Executor | Any,
    budget: int = DEFAULT_NEAREST_BUDGET,
    seed: int = 0,
) -> Nearest:
    """The failing point closest to nominal found from ``counterexample`` within ``budget`` simulations.

    Args:
        sweep, controller: What is searched (as :func:`~nlmpc_mj.falsification.search.falsify`).
        space: The box.
        counterexample: A falsifying point, in unit coordinates.
        evaluation: Its simulation (it must falsify).
        pool: The executor each round runs on.
        budget: The most simulations to run (0: the counterexample itself).
        seed: Of phase 2's directions.
    """
    search = _Search(sweep, controller, space, pool, budget)
    best = (np.asarray(counterexample, dtype=float), evaluation)
    start = space.closest_to_nominal()
    bracket = _segment(search, start, best)
    if bracket is not None:
        best = bracket[1]
        _around(search, best, np.random.default_rng(seed))
        best = search.best or best
    point, found = search.best or best
    return Nearest(
        tuple(float(v) for v in point),
        found,
        space.distance(point),
        space.offsets(point),
        search.used,
        None if bracket is None else space.distance(bracket[0]),
    )


class _Search:
    """The budget, the batches on the pool, and the closest failing point so far."""

    def __init__(self, sweep: Sweep, controller: str, space: Space, pool: Any, budget: int) -> None:
        self.sweep, self.controller, self.space, self.pool = sweep, controller, space, pool
        self.left, self.used = budget, 0
        self.best: tuple[np.ndarray, Evaluation] | None = None

    def run(self, points: list[np.ndarray]) -> list[Evaluation]:
        """Simulate as many of ``points`` as the budget allows (in order); their evaluations."""
        points = points[: self.left]
        if not points:
            return []
        found = evaluate(self.sweep, self.controller, [self.space.values(p) for p in points], self.pool)
        self.left -= len(points)
        self.used += len(points)
        for p, e in zip(points, found, strict=True):
            if e.falsifies and (self.best is None or self.space.distance(p) < self.space.distance(self.best[0])):
                self.best = (p, e)
        return found


def _segment(
    search: _Search, start: np.ndarray, failing: tuple[np.ndarray, Evaluation]
) -> tuple[np.ndarray, tuple[np.ndarray, Evaluation]] | None:
    """Phase 1: the bracket (last passing point, first failing point and its evaluation) on the segment from
    ``start`` to the failing point; None if ``start`` itself fails (then it is ``search.best``)."""
    end = failing[0]
    length = float(np.linalg.norm(end - start))
    if length == 0.0:  # the counterexample is the box's point closest to nominal
        search.best = failing
        return None
    a, b, b_eval = 0.0, 1.0, failing[1]
    first = True
    while (b - a) * length > RESOLUTION and search.left > 0:
        ts = [a + (b - a) * j / (BATCH + 1) for j in range(0 if first else 1, BATCH + 1)]
        found = search.run([start + t * (end - start) for t in ts])
        if not found:
            break
        failing_at = [i for i, e in enumerate(found) if e.falsifies]
        if failing_at and first and failing_at[0] == 0:
            return None  # the box's point closest to nominal fails
        if failing_at:
            i = failing_at[0]
            a, b, b_eval = (ts[i - 1] if i > 0 else a), ts[i], found[i]
        else:
            a = ts[len(found) - 1]
        first = False
    return start + a * (end - start), (start + b * (end - start), b_eval)


def _around(search: _Search, failing: tuple[np.ndarray, Evaluation], rng: np.random.Generator) -> None:
    """Phase 2: closer failing points in directions around the current one (they become ``search.best``)."""
    space = search.space
    nominal = space.nominal
    point = failing[0]
    if search.best is None or space.distance(point) < space.distance(search.best[0]):
        search.best = failing
    eta, sigma = ETA0, SIGMA0 if space.size > 1 else 0.0
    while search.left > 0:
        assert search.best is not None
        point = search.best[0]
        r = space.distance(point)
        if r == 0.0:
            return
        if eta * r < RESOLUTION:
            if sigma < SIGMA_MIN:
                return
            sigma, eta = sigma / 2, ETA0
        v = (point - nominal) / r
        candidates = []
        for _ in range(BATCH):
            d = v + sigma * rng.standard_normal(space.size)
            d /= np.linalg.norm(d)
            candidates.append(np.clip(nominal + (1.0 - eta) * r * d, 0.0, 1.0))
        before = search.best
        search.run(candidates)
        eta = min(1.5 * eta, 0.5) if search.best is not before else eta / 2
