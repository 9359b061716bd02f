"""The optimisers of a search, behind one ask/tell interface over the unit box [0, 1]^d: they see points and
values only, never a config or a robot.

- ``random``: uniform draws (numpy's Generator), the reference every other optimiser is measured against;
- ``cmaes``: CMA-ES (Hansen's ``cma``), bounded to the box, restarted from a new random mean when it stops;
- ``tpe``: Optuna's tree-structured Parzen estimator, a model-based (Bayesian) optimiser, multivariate, with
  the constant liar so that a generation's points are asked before any is told.

Each is seeded, and its generations have a fixed size (not the number of workers), so that a seed gives the
same points on any pool.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from nlmpc_mj.errors import ConfigError

RANDOM_GENERATION = 8
"""Points per generation of the uniform random search (any size gives the same draws, in the same order)."""
CMA_SIGMA0 = 0.3
"""CMA-ES's initial step size, in units of the box's side (a third of it: the box is explored from the start)."""
TPE_GENERATION = 4
"""Points per generation of TPE: asked together (the constant liar keeps them apart), then told."""
TPE_STARTUP = 10
"""TPE's fewest random draws before its model is used (Optuna's default), for a box of up to 6 dimensions."""
TPE_STARTUP_PER_DIMENSION = 1.5
"""And at least this many per dimension: with 10 draws in the Monte Carlo's 17 dimensions its model took over
from too little and found a counterexample in 6 of 10 seeds, with 25 in 9 of 10 (docs/falsification.md)."""


def tpe_startup(dimension: int) -> int:
    """TPE's random draws before its model in a box of ``dimension`` dimensions: max(10, ceil(1.5 d))."""
    return max(TPE_STARTUP, math.ceil(TPE_STARTUP_PER_DIMENSION * dimension))


class Optimizer(Protocol):
    """Minimises a function over [0, 1]^d, a generation at a time."""

    name: str

    def ask(self) -> np.ndarray:
        """The next generation: an (n, d) array of points in [0, 1]^d."""
        ...

    def tell(self, points: np.ndarray, values: Sequence[float]) -> None:
        """The finite values of the points :meth:`ask` returned last, in order (lower is better)."""
        ...


class RandomSearch:
    """Uniform draws from the box: generation after generation of :data:`RANDOM_GENERATION` points."""

    name = "random"

    def __init__(self, dimension: int, seed: int, generation: int = RANDOM_GENERATION) -> None:
        self.dimension, self.generation = dimension, generation
        self.rng = np.random.default_rng(seed)

    def ask(self) -> np.ndarray:
        return self.rng.uniform(0.0, 1.0, (self.generation, self.dimension))

    def tell(self, points: np.ndarray, values: Sequence[float]) -> None:
        pass


class CmaEs:
    """CMA-ES on the box (``cma``'s BoundTransform), its default population 4 + 3 ln d, restarted on stop.

    Its normal draws come from this optimiser's own Generator (``cma``'s ``randn`` option), not numpy's global
    state, so that two searches in one process do not share a stream. A one-dimensional box is searched in two
    dimensions, the second ignored: ``cma`` 4.6's bound handling fails in one dimension once a point reaches a
    face of the box (its usual optimum, for one monotone key).
    """

    name = "cmaes"

    def __init__(self, dimension: int, seed: int, sigma0: float = CMA_SIGMA0) -> None:
        self.dimension, self.sigma0 = dimension, sigma0
        self.rng = np.random.default_rng(seed)
        self.restarts = 0
        self._es = self._start()
        self._asked: list[Any] = []

    def _start(self) -> Any:
        import cma

        options = {
            "bounds": [0.0, 1.0],
            "seed": math.nan,  # no global seeding: the draws are randn's
            "randn": _randn(self.rng),
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        internal = max(self.dimension, 2)
        return cma.CMAEvolutionStrategy(self.rng.uniform(0.0, 1.0, internal), self.sigma0, options)

    def ask(self) -> np.ndarray:
        if self._es.stop():
            self.restarts += 1
            self._es = self._start()
        self._asked = self._es.ask()
        points = np.array(self._asked, dtype=float)[:, : self.dimension]
        return np.clip(points, 0.0, 1.0)  # BoundTransform's are inside already

    def tell(self, points: np.ndarray, values: Sequence[float]) -> None:
        self._es.tell(self._asked, [float(v) for v in values])


def _randn(rng: np.random.Generator) -> Callable[..., np.ndarray]:
    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    return randn


class Tpe:
    """Optuna's TPE sampler (multivariate, constant liar), seeded; :func:`tpe_startup` random draws first."""

    name = "tpe"

    def __init__(self, dimension: int, seed: int, generation: int = TPE_GENERATION) -> None:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.dimension, self.generation = dimension, generation
        sampler = optuna.samplers.TPESampler(
            seed=seed, multivariate=True, constant_liar=True, n_startup_trials=tpe_startup(dimension)
        )
        self.study = optuna.create_study(direction="minimize", sampler=sampler)
        self._trials: list[Any] = []

    def ask(self) -> np.ndarray:
        self._trials = [self.study.ask() for _ in range(self.generation)]
        return np.array([[t.suggest_float(f"x{i}", 0.0, 1.0) for i in range(self.dimension)] for t in self._trials])

    def tell(self, points: np.ndarray, values: Sequence[float]) -> None:
        for trial, value in zip(self._trials, values, strict=True):
            self.study.tell(trial, float(value))


OPTIMIZERS: dict[str, Callable[[int, int], Optimizer]] = {"random": RandomSearch, "cmaes": CmaEs, "tpe": Tpe}
"""The optimisers by name (``--optimizer``): each a factory of (dimension, seed)."""


def make_optimizer(name: str, dimension: int, seed: int) -> Optimizer:
    """The optimiser ``name`` over [0, 1]^dimension, seeded.

    Raises:
        ConfigError: an unknown name (naming the valid ones).
    """
    if name not in OPTIMIZERS:
        raise ConfigError("--optimizer", "", f"unknown optimiser {name!r}; valid: {', '.join(OPTIMIZERS)}")
    return OPTIMIZERS[name](dimension, seed)
