"""Robustness margins: the largest deviation from nominal, each way, that still passes, by bisection.

A value *passes* when at least ``margin.pass_rate`` of its replicates pass the sweep's criterion. The
replicates of one value share nothing but the value: each has its own seed and initial-condition
perturbation, the same for every value and controller (common random numbers, so the bisection
compares like with like). Every (controller, key, direction) search is advanced by this process; the
replicates of each value it asks for run as separate tasks on the executor, so all searches and
replicates share the workers. The search assumes the passing region around nominal is an interval. It
checks the nominal value and the range end first: a search that passes at the end is "> range".

A replicate whose worker process dies is retried once alone, as a sweep's trial is (docs/faults.md); one
that kills its worker again, or raises, has no result and counts as a failing replicate. Such replicates
are counted (:attr:`Evaluation.lost`), named in margins.md, and make :func:`exit_status` 3.
"""

from __future__ import annotations

import json
from collections import deque
from concurrent.futures import Executor
from dataclasses import asdict, dataclass, field
from typing import Any

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.errors import ConfigError
from nlmpc_mj.robustness.runner import EXIT_INCOMPLETE, RESULT_STATUSES, Crash, Failure, Task, run_tasks, run_trial
from nlmpc_mj.robustness.spec import MarginSpec, Sweep, linked, margin_replicates, pass_bound, trial_config
from nlmpc_mj.robustness.stats import wilson_interval


@dataclass(frozen=True)
class Evaluation:
    """The replicates of one value.

    Attributes:
        value: The key's value.
        passed: Replicates that passed.
        trials: Replicates run.
        first_failure: The reason of the first failing replicate ("" if none failed).
        lost: Replicates without a result (their worker died twice, or they raised), counted as failing.
        lost_reason: Why the first of them has none ("" if none).
    """

    value: float
    passed: int
    trials: int
    first_failure: str = ""
    lost: int = 0
    lost_reason: str = ""

    def passes(self, rate: float) -> bool:
        """At least ``rate`` of the replicates passed."""
        return self.trials > 0 and self.passed >= rate * self.trials - 1e-9


@dataclass(frozen=True)
class Margin:
    """One search's outcome.

    Attributes:
        controller, key, direction: What was searched ("+" towards high, "-" towards low).
        margin: Largest passing deviation from nominal found (lower bound, within resolution).
        beyond_range: The range end itself passed.
        fails_at_nominal: Nominal did not pass (margin 0).
        evaluations: Values evaluated.
        pass_rate: The fraction of replicates a value needed.
        good: The passing value the margin is read from (the bracket's inner end).
        bad: The failing value closest to it (the bracket's outer end; None if the range end passed).
        history: Every evaluation, in the order run.
    """

    controller: str
    key: str
    direction: str
    margin: float
    beyond_range: bool
    fails_at_nominal: bool
    evaluations: int
    pass_rate: float = 0.9
    good: Evaluation | None = None
    bad: Evaluation | None = None
    history: list[Evaluation] = field(default_factory=list)

    @property
    def trials(self) -> int:
        """Trials run by the search."""
        return sum(e.trials for e in self.history)

    @property
    def first_failure(self) -> str:
        return self.bad.first_failure if self.bad is not None else ""

    @property
    def lost(self) -> int:
        """Replicates of the search without a result (crashed or raised), counted as failing."""
        return sum(e.lost for e in self.history)


class Search:
    """Bisection between nominal (which must pass) and a range end, one evaluation at a time.

    Call :meth:`next_value` for the value to evaluate next (None when done) and :meth:`record` with its
    evaluation.
    """

    def __init__(self, controller: str, key: str, direction: str, spec: MarginSpec, pass_rate: float) -> None:
        self.controller, self.key, self.direction = controller, key, direction
        self.nominal, self.end = spec.nominal, spec.low if direction == "-" else spec.high
        self.resolution, self.pass_rate = spec.resolution, pass_rate
        self.history: list[Evaluation] = []
        self.good: Evaluation | None = None
        self.bad: Evaluation | None = None
        self.result: Margin | None = None

    def next_value(self) -> float | None:
        if self.result is not None:
            return None
        if not self.history:
            return self.nominal
        if len(self.history) == 1:
            return self.end
        assert self.good is not None and self.bad is not None
        return 0.5 * (self.good.value + self.bad.value)

    def record(self, evaluation: Evaluation) -> None:
        self.history.append(evaluation)
        ok = evaluation.passes(self.pass_rate)
        if len(self.history) == 1:  # nominal
            if not ok:
                self._finish(0.0, False, True, None, evaluation)
            else:
                self.good = evaluation
            return
        if ok:
            self.good = evaluation
        else:
            self.bad = evaluation
        if len(self.history) == 2 and ok:  # the range end passes
            self._finish(abs(self.end - self.nominal), True, False, evaluation, None)
            return
        assert self.good is not None and self.bad is not None
        if abs(self.bad.value - self.good.value) <= self.resolution:
            self._finish(abs(self.good.value - self.nominal), False, False, self.good, self.bad)

    def _finish(self, margin: float, beyond: bool, at_nominal: bool, good, bad) -> None:
        self.result = Margin(
            self.controller,
            self.key,
            self.direction,
            margin,
            beyond,
            at_nominal,
            len(self.history),
            self.pass_rate,
            good,
            bad,
            list(self.history),
        )


def run_margins(sweep: Sweep, pool: Executor | Any) -> list[Margin]:
    """Every (controller, margin key, direction) search, their replicates in parallel on ``pool``."""
    searches: list[Search] = []
    for controller in sweep.controllers:
        for key, spec in sweep.margin.items():
            for direction, end in (("-", spec.low), ("+", spec.high)):
                if end != spec.nominal:
                    searches.append(Search(controller, key, direction, spec, sweep.margin_pass_rate))
    replicates = margin_replicates(sweep)
    tasks: deque[Task[tuple[int, float, int]]] = deque()
    rows: dict[int, dict[int, dict[str, Any]]] = {}
    counter = 0

    def submit(s: int) -> None:
        nonlocal counter
        search = searches[s]
        value = search.next_value()
        if value is None:
            return
        rows[s] = {}
        settings = dict.fromkeys(linked(search.key), float(value))
        for r, (seed, perturbation) in enumerate(replicates):
            counter += 1
            trial = {
                "index": counter,
                "controller": search.controller,
                "level": "margin",
                "replicate": r,
                "seed": seed,
                "params": {},
            }
            # the typed config, made here once: [set], the controller's table, the value, perturbation and seed
            config = _config(sweep, search.controller, {**settings, **perturbation, "seed": seed})
            args = (str(sweep.base), config, trial, pass_bound(sweep), None)
            tasks.append(((s, value, r), run_trial, args))

    for s in range(len(searches)):
        submit(s)
    for (s, value, r), outcome in run_tasks(pool, tasks):
        if isinstance(outcome, Crash | Failure):  # no result: a failing replicate
            row = {"passed": False, "status": "crashed" if isinstance(outcome, Crash) else "error"}
            row["error"] = outcome.reason
        else:
            row = outcome
        batch = rows[s]
        batch[r] = row
        if len(batch) == len(replicates):
            searches[s].record(_evaluation(value, [batch[i] for i in sorted(batch)]))
            submit(s)
    return [s.result for s in searches if s.result is not None]


def _config(sweep: Sweep, controller: str, values: dict[str, Any]) -> ExperimentConfig | ConfigError:
    """The evaluation's typed config, or the ConfigError of a value that makes it invalid (a failing replicate)."""
    try:
        return trial_config(sweep, controller, values)
    except ConfigError as exc:
        return exc


def _evaluation(value: float, batch: list[dict[str, Any]]) -> Evaluation:
    failures = [r for r in batch if not r.get("passed")]
    reason = ""
    if failures:
        r = failures[0]
        reason = str(r.get("failure_reason") or r.get("error") or f"final error {r.get('final_position_error')}")
    lost = [r for r in batch if "status" in r and r["status"] not in RESULT_STATUSES]
    lost_reason = str(lost[0].get("error") or lost[0]["status"]) if lost else ""
    return Evaluation(float(value), len(batch) - len(failures), len(batch), reason, len(lost), lost_reason)


def exit_status(margins: list[Margin]) -> int:
    """The margin command's exit status: 0 if every replicate ran to a result, else 3
    (:data:`~nlmpc_mj.robustness.runner.EXIT_INCOMPLETE`): some crashed its worker twice or raised."""
    return EXIT_INCOMPLETE if any(m.lost for m in margins) else 0


def exit_message(margins: list[Margin]) -> str:
    """One line for stderr on the replicates without a result ("" if none)."""
    lost = sum(m.lost for m in margins)
    if not lost:
        return ""
    first = next(e for m in margins for e in m.history if e.lost)
    return (
        f"{lost} of {sum(m.trials for m in margins)} margin replicates have no result (counted as failing); "
        f"first at {first.value:g}: {first.lost_reason}"
    )


def margins_markdown(sweep: Sweep, margins: list[Margin], command: str) -> str:
    """margins.md: one row per controller and key, the margin each way with its bracket."""
    lines = [
        f"# Robustness margins: {sweep.name}",
        "",
        f"Produced by `{command}`. For each key, the largest deviation from nominal that still passes, searched by "
        "bisection to the stated resolution. A value passes when at least "
        f"{sweep.margin_pass_rate:.0%} of its {sweep.replicates} replicates pass (complete with final position "
        f"error <= {sweep.criterion.final_position_error} m); each replicate has its own seed and initial-condition "
        "perturbation, the same for every value and controller. Each cell gives the margin, then the bracket: the "
        "passing value it is read from and the nearest failing value, each with its replicates passed, and the "
        "Wilson 95% interval of the pass rate at the failing value. '> range' means the end of the search range "
        "still passes.",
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
    trials = sum(m.trials for m in margins)
    lines += ["", f"{len(margins)} searches, {trials} trials."]
    lost = sum(m.lost for m in margins)
    if lost:
        lines += [
            "",
            f"{lost} replicates had no result (their worker process died twice, or the trial raised) and count as "
            f"failing: {exit_message(margins)}.",
        ]
    return "\n".join(lines) + "\n"


def _cell(m: Margin, spec: MarginSpec) -> str:
    if m.fails_at_nominal:
        e = m.history[0]
        return f"fails at nominal ({e.passed}/{e.trials})"
    sign = -1 if m.direction == "-" else 1
    value = spec.nominal + sign * m.margin
    good = m.good
    if m.beyond_range and good is not None:
        return f"> range ({value:g}: {good.passed}/{good.trials})"
    assert good is not None and m.bad is not None
    lo, hi = wilson_interval(m.bad.passed, m.bad.trials)
    return (
        f"{m.margin:.3g}: passes {good.passed}/{good.trials} at {good.value:.4g}, "
        f"{m.bad.passed}/{m.bad.trials} at {m.bad.value:.4g} [{lo:.2f}, {hi:.2f}]"
    )


def margins_json(margins: list[Margin]) -> bytes:
    """Every search with its evaluations, as JSON (plain data)."""
    data = [{**asdict(m), "trials": m.trials} for m in margins]
    return (json.dumps(data, indent=1) + "\n").encode()


def margins_figure(sweep: Sweep, margins: list[Margin]) -> bytes:
    """A bar chart: per key, each controller's margin below (left) and above (right) nominal, as a
    fraction of the search range on that side; the whisker reaches the failing end of the bracket."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from nlmpc_mj.outputs.figure import png_bytes

    keys = list(sweep.margin)
    controllers = list(sweep.controllers)
    fig, ax = plt.subplots(figsize=(10, 0.6 * len(keys) * len(controllers) + 1.5), layout="constrained")
    height = 0.8 / max(len(controllers), 1)
    for j, controller in enumerate(controllers):
        for d, sign in (("-", -1), ("+", 1)):
            values, ys, outer = [], [], []
            for i, key in enumerate(keys):
                spec = sweep.margin[key]
                side = abs((spec.low if d == "-" else spec.high) - spec.nominal)
                found = [m for m in margins if m.controller == controller and m.key == key and m.direction == d]
                if found and side > 0:
                    m = found[0]
                    values.append(sign * m.margin / side)
                    ys.append(i + j * height)
                    far = abs(m.bad.value - spec.nominal) if m.bad is not None else m.margin
                    outer.append(sign * far / side - values[-1])
            errors = np.array([np.minimum(outer, 0) * -1, np.maximum(outer, 0)]) if outer else None
            ax.barh(ys, values, height=height, color=f"C{j}", xerr=errors, label=controller if d == "+" else None)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(np.arange(len(keys)) + 0.4 - height / 2, [k.rsplit(".", 1)[-1] for k in keys])
    ax.set_xlim(-1.05, 1.05)
    ax.set_xlabel("margin as a fraction of the search range (left: below nominal, right: above; 1 = > range)")
    ax.set_title(
        f"{sweep.name}: a value passes when >= {sweep.margin_pass_rate:.0%} of its {sweep.replicates} replicates "
        "pass; whiskers reach the first failing value",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    return png_bytes(fig)
