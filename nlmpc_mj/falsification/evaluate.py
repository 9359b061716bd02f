"""The simulation seam of a search: a batch of points of one controller run on the workers (the sweep's
``run_trial``), each row read as its requirements' robustness.

A point is the searched keys' values (dotted sweep keys, as :meth:`~nlmpc_mj.falsification.space.Space.values`
gives them). Every point of a search runs once, with one seed derived from the sweep's seed (the same for
every point and controller: common random numbers, so two points differ by their values only); a sweep's
``replicates`` and ``[replicate]`` perturbation do not apply.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.errors import ConfigError
from nlmpc_mj.requirements import column
from nlmpc_mj.robustness.runner import RESULT_STATUSES, Crash, Failure, run_tasks, run_trial
from nlmpc_mj.robustness.spec import Sweep, linked, pass_bound, requirement_names, trial_config

SEED_KEY = (5,)
"""The spawn key of the search's simulation seed under the sweep's seed (the sweep's trials use 0 to 4)."""


@dataclass(frozen=True)
class Evaluation:
    """One simulation of one point.

    Attributes:
        values: The searched keys' values (dotted sweep keys; lists for list keys), in their units.
        status: The run's status ("completed", "failed"), or "error" / "crashed" for a run without a result.
        robustness: The minimum robustness over the requirements (positive: every requirement satisfied by at
            least that much; negative: some requirement violated; -inf: a run that did not complete, under the
            pass rule), or None for a failed evaluation (no result: it raised, or its worker died).
        passed: The run's verdict: it completed and every requirement is satisfied (None for a failed
            evaluation).
        requirements: Each requirement's robustness (empty for a failed evaluation).
        reason: Why the run ended early or has no result ("" if it completed).
        row: The run's results.csv row (:func:`~nlmpc_mj.robustness.runner.run_trial`).
    """

    values: dict[str, Any]
    status: str
    robustness: float | None
    passed: bool | None = None
    requirements: dict[str, float] = field(default_factory=dict)
    reason: str = ""
    row: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def failed(self) -> bool:
        """No result: not a counterexample, whatever it is told to the optimiser."""
        return self.robustness is None

    @property
    def falsifies(self) -> bool:
        """A counterexample: a run with a result that does not pass (some requirement violated, robustness < 0;
        or, rarely, a run that did not complete although its formulas hold)."""
        return self.robustness is not None and (self.robustness < 0 or self.passed is False)


def simulation_seed(sweep: Sweep) -> int:
    """The seed of every simulation of a search of ``sweep`` (sensor noise), from the sweep's seed."""
    return int(np.random.SeedSequence(sweep.seed, spawn_key=SEED_KEY).generate_state(1)[0])


def point_values(sweep: Sweep, values: Mapping[str, Any]) -> dict[str, Any]:
    """The overrides of one point: each searched key set (linked keys each), and the search's seed."""
    out = {real: v for key, v in values.items() for real in linked(key)}
    return {**out, "seed": simulation_seed(sweep)}


def point_config(sweep: Sweep, controller: str, values: Mapping[str, Any]) -> ExperimentConfig | ConfigError:
    """The typed config of one point's run, or the ConfigError of a value that makes it invalid (a failed
    evaluation, not the search's end)."""
    try:
        return trial_config(sweep, controller, point_values(sweep, values))
    except ConfigError as exc:
        return exc


def requirement_robustness(sweep: Sweep, row: Mapping[str, Any]) -> dict[str, float]:
    """Each requirement's robustness in a finished run's row (:func:`~nlmpc_mj.robustness.spec.requirement_names`:
    the pass rule ``pass`` where it applies, bound minus final position error [m] or -inf for a run that did not
    complete; then each formula's, in its predicates' unit)."""
    return {name: float(row[column(name)]) for name in requirement_names(sweep)}


def evaluate(
    sweep: Sweep,
    controller: str,
    points: Sequence[Mapping[str, Any]],
    pool: Executor | Any,
    recordings: Sequence[str | None] | None = None,
) -> list[Evaluation]:
    """Simulate ``points`` for ``controller`` of ``sweep`` on ``pool``, in parallel; their evaluations in order.

    Args:
        sweep: A loaded sweep (:func:`~nlmpc_mj.robustness.spec.load_sweep`).
        controller: A name of its [controllers].
        points: Each point's values: dotted sweep keys to numbers or lists, in the keys' units (a point may
            give any keys, not only the searched ones).
        pool: An executor (:func:`~nlmpc_mj.robustness.runner.executor`: local processes or Dask), or any
            object with ``submit``.
        recordings: Per point, the path of a Rerun recording to write, or None (default: none).

    Returns:
        One :class:`Evaluation` per point, in the order given (whatever order they finish in). A point whose
        config is invalid, whose run raised or whose worker died twice is a failed evaluation (robustness
        None) with its reason.
    """
    rrd = list(recordings) if recordings is not None else [None] * len(points)
    seed = simulation_seed(sweep)
    tasks = []
    for i, values in enumerate(points):
        trial = {"index": i, "controller": controller, "level": "falsify", "seed": seed, "params": {}}
        args = (str(sweep.base), point_config(sweep, controller, values), trial, pass_bound(sweep))
        tasks.append((i, run_trial, (*args, rrd[i])))
    out: dict[int, Evaluation] = {}
    for i, outcome in run_tasks(pool, tasks):
        out[i] = _evaluation(sweep, dict(points[i]), outcome)
    return [out[i] for i in range(len(points))]


def _evaluation(sweep: Sweep, values: dict[str, Any], outcome: Any) -> Evaluation:
    if isinstance(outcome, Crash | Failure):
        status = "crashed" if isinstance(outcome, Crash) else "error"
        return Evaluation(values, status, None, reason=outcome.reason)
    row = dict(outcome)
    status = str(row.get("status"))
    if status not in RESULT_STATUSES:
        return Evaluation(values, status, None, reason=str(row.get("error") or row.get("failure_reason") or status))
    requirements = requirement_robustness(sweep, row)
    robustness = min(requirements.values(), default=math.inf)
    reason = str(row.get("failure_reason") or "")
    return Evaluation(values, status, robustness, bool(row.get("passed")), requirements, reason, row)
