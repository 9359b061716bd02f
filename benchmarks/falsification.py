"""Falsification benchmark: the project's optimisers beside PSY-TaLiRo's on the problems of experiments/falsification/.

Run: python benchmarks/falsification.py [--problems a,b] [--seeds N] [--budget N] [--workers N]
     [--optimizers a,b] [--json FILE] [--replay DIR]

For each problem (a sweep file with one controller) and each optimiser, over optimiser seeds 0 .. N-1: the
falsification rate (seeds that found a counterexample within the budget) and the median number of simulations to
the first counterexample, over the seeds that found one (and, over every seed, with the budget counted for those
that did not: a lower bound of what the optimiser needs).

Every optimiser runs on the same simulations: nlmpc_mj.falsification.evaluate, one run per point with the
sweep's simulation seed, the objective the minimum robustness over the requirements, a counterexample a run with
a result that does not pass, a failed evaluation never one (the optimiser is told the highest robustness seen, as
nlmpc_mj.falsification.search does). The project's optimisers (random, cmaes, tpe) run through
nlmpc_mj.falsification.falsify. PSY-TaLiRo's (UniformRandom, DualAnnealing) run through their own
``Optimizer.optimize(func, params)``, on the box of the keys' values (TestOptions' static inputs), with
:class:`StaliroObjective` as the objective function: it evaluates the batches the optimiser asks for in
generations of the project's random search (8) on the same pool, counts the simulations in the order asked, and
stops the optimiser at the first counterexample or at the budget (PSY-TaLiRo's ``min_cost`` stops at a cost
below 0, which is the same point, but evaluates one sample at a time). UniformRandom given seed s draws the same
numbers as the project's random search given s (both take numpy's default_rng(s) stream in order), so their
counts agree: a check of the adapter, not two measurements.

Generations run in parallel on ``executor(--workers)``; the seeds of one optimiser run ``--workers`` at a time
(threads sharing the pool), which keeps both workers busy for DualAnnealing, whose samples come one at a time.
A seed's count does not depend on either.

``--replay DIR``: per problem, the first counterexample found (the project's optimisers first) is written as
DIR/<problem>/counterexample.toml, run with ``nlmpc-mj run``, and its metrics compared with the search's row.
--json writes every seed's result, the tables, the targets and the provenance (versions, commit, platform).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from nlmpc_mj.errors import ConfigError
from nlmpc_mj.falsification import Evaluation, Space, falsify, search_space
from nlmpc_mj.falsification import evaluate as evaluation
from nlmpc_mj.falsification.evaluate import point_config
from nlmpc_mj.falsification.experiment import experiment_toml
from nlmpc_mj.falsification.optimizers import RANDOM_GENERATION
from nlmpc_mj.falsification.search import penalised
from nlmpc_mj.provenance import provenance
from nlmpc_mj.requirements import outcome
from nlmpc_mj.robustness.runner import executor
from nlmpc_mj.robustness.spec import Sweep, load_sweep, pass_bound, requirement_names

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS_DIR = ROOT / "experiments" / "falsification"
PROBLEMS = {"attraction": 200, "montecarlo_feasible": 200, "tracking": 100, "turtlebot3": 200}
"""Each problem (experiments/falsification/<name>.toml) and its budget of simulations per seed: 200, and 100 for
tracking, whose simulation (25 s of MuJoCo, a 20-step horizon every 0.1 s) costs about 4 times fig. 7's."""
PROJECT = ("random", "cmaes", "tpe")
STALIRO = ("staliro-random", "staliro-annealing")
"""PSY-TaLiRo's UniformRandom and DualAnnealing."""
OPTIMIZERS = (*PROJECT, *STALIRO)
SPEEDUP = 5.0
"""Target: where random needs >= SPEEDUP_FROM simulations (median), the best project optimiser needs at most 1/5."""
SPEEDUP_FROM = 50
ATTRACTION_TARGET = (200, 9)
"""Target: falsify finds a non-converging start of fig. 7 in at most 200 simulations in at least 9 of 10 seeds."""


class StopSearch(Exception):  # noqa: N818 (not an error: the search's end)
    """Raised through a PSY-TaLiRo optimiser to end its search: a counterexample, or the budget spent."""


@dataclass
class StaliroObjective:
    """PSY-TaLiRo's objective function (``staliro.optimizers.ObjFunc``) on the project's evaluation.

    Each sample (the keys' values, in the order of ``space.dimensions``) is simulated by
    :func:`nlmpc_mj.falsification.evaluate` on ``pool``, a batch in generations of ``generation`` points in
    parallel; the optimiser is told each robustness (a failed evaluation: the highest seen,
    :func:`~nlmpc_mj.falsification.search.penalised`). The evaluations are counted in the order asked; at the
    first counterexample, or when ``budget`` have been counted, :class:`StopSearch` is raised (the points after a
    counterexample in its generation ran, but are not counted: as in :func:`~nlmpc_mj.falsification.falsify`).
    """

    sweep: Sweep
    controller: str
    space: Space
    pool: Executor | Any
    budget: int
    generation: int = RANDOM_GENERATION
    history: list[Evaluation] = field(default_factory=list)

    @property
    def falsified(self) -> bool:
        return bool(self.history) and self.history[-1].falsifies

    def values(self, sample: Any) -> dict[str, Any]:
        """A sample's values as the points of :func:`~nlmpc_mj.falsification.evaluate` (list keys as lists)."""
        out: dict[str, Any] = {}
        for d, v in zip(self.space.dimensions, np.asarray(sample.values, dtype=float), strict=True):
            if d.index is None:
                out[d.key] = float(v)
            else:
                out.setdefault(d.key, []).append(float(v))
        return out

    def eval_sample(self, sample: Any) -> float:
        return self.eval_samples([sample])[0]

    def eval_samples(self, samples: Iterable[Any]) -> list[float]:
        samples = list(samples)
        told: list[float] = []
        for start in range(0, len(samples), self.generation):
            room = self.budget - len(self.history)
            if room <= 0:
                raise StopSearch
            batch = samples[start : start + min(self.generation, room)]
            evaluations = evaluation(self.sweep, self.controller, [self.values(s) for s in batch], self.pool)
            for e in evaluations:
                self.history.append(e)
                if e.falsifies:
                    raise StopSearch
            told += penalised(evaluations, self.history)
        if len(self.history) >= self.budget and len(told) < len(samples):
            raise StopSearch
        return told


def staliro_search(
    sweep: Sweep, controller: str, optimizer: str, budget: int, seed: int, pool: Executor | Any, space: Space
) -> StaliroObjective:
    """One PSY-TaLiRo search to the first counterexample or the budget; its objective holds the history."""
    import staliro
    from staliro.optimizers import DualAnnealing, Optimizer, UniformRandom

    options = staliro.TestOptions(
        static_inputs={d.name: (d.low, d.high) for d in space.dimensions}, iterations=budget, seed=seed + 1
    )
    opt = UniformRandom() if optimizer == "staliro-random" else DualAnnealing()
    objective = StaliroObjective(sweep, controller, space, pool, budget)
    params = Optimizer.Params(seed=seed, budget=budget, input_bounds=options.intervals())
    with contextlib.suppress(StopSearch):
        opt.optimize(objective, params)
    return objective


@dataclass(frozen=True)
class SeedResult:
    """One seed's search: found or not, the count to the first counterexample (or the budget), its point."""

    seed: int
    falsified: bool
    simulations: int
    lowest: float | None
    failed_evaluations: int
    counterexample: dict[str, Any] | None
    wall_s: float
    evaluation: Evaluation | None = field(default=None, repr=False, compare=False)

    def as_json(self) -> dict[str, Any]:
        lowest = self.lowest if self.lowest is None or math.isfinite(self.lowest) else str(self.lowest)
        return {
            "seed": self.seed,
            "falsified": self.falsified,
            "simulations": self.simulations,
            "lowest_robustness": lowest,
            "failed_evaluations": self.failed_evaluations,
            "counterexample": self.counterexample,
            "wall_s": round(self.wall_s, 3),
        }


def search(sweep: Sweep, space: Space, optimizer: str, budget: int, seed: int, pool: Any) -> SeedResult:
    """One seed of one optimiser on one problem (its only controller)."""
    controller = next(iter(sweep.controllers))
    start = time.perf_counter()
    if optimizer in PROJECT:
        result = falsify(sweep, controller, optimizer, budget, seed, pool, space)
        history, found = list(result.history), result.falsified
    else:
        objective = staliro_search(sweep, controller, optimizer, budget, seed, pool, space)
        history, found = objective.history, objective.falsified
    wall = time.perf_counter() - start
    scored = [e.robustness for e in history if e.robustness is not None]
    example = history[-1] if found else None
    values = None if example is None else {"values": example.values, "robustness": _finite(example.robustness)}
    failed = sum(e.failed for e in history)
    return SeedResult(seed, found, len(history), min(scored, default=None), failed, values, wall, example)


def run_optimizer(
    sweep: Sweep, space: Space, optimizer: str, budget: int, seeds: Sequence[int], pool: Any, workers: int
) -> list[SeedResult]:
    """Every seed of one optimiser, ``workers`` seeds at a time (threads sharing the pool), in seed order."""
    with ThreadPoolExecutor(max_workers=max(1, workers)) as threads:
        return list(threads.map(lambda s: search(sweep, space, optimizer, budget, s, pool), seeds))


def summary(results: Sequence[SeedResult], budget: int) -> dict[str, Any]:
    """Falsification rate; median simulations over the seeds that found one, and over all with the budget."""
    found = [r.simulations for r in results if r.falsified]
    everyone = [r.simulations if r.falsified else budget for r in results]
    return {
        "falsified": len(found),
        "seeds": len(results),
        "rate": len(found) / len(results) if results else math.nan,
        "median_found": float(np.median(found)) if found else None,
        "median_all": float(np.median(everyone)) if everyone else None,
        "simulations": [r.simulations for r in results],
        "simulations_found": found,
    }


def ranking(s: dict[str, Any]) -> tuple[float, float]:
    """Better first: a higher falsification rate, then fewer simulations (median over all seeds)."""
    return (-s["rate"], s["median_all"])


def targets(table: dict[str, dict[str, dict[str, Any]]], budgets: dict[str, int]) -> dict[str, Any]:
    """Each target of issue 20 on the measured table: met or not, with the figures."""
    out: dict[str, Any] = {"speedup": {}, "not_behind_psy_taliro": {}}
    for problem, rows in table.items():
        project = {k: v for k, v in rows.items() if k in PROJECT}
        theirs = {k: v for k, v in rows.items() if k in STALIRO}
        best = min(project, key=lambda k: ranking(project[k])) if project else None
        if "random" in rows and best is not None:
            need = rows["random"]["median_all"]
            applies = need >= SPEEDUP_FROM
            out["speedup"][problem] = {
                "random_median_all": need,
                "best": best,
                "best_median_all": project[best]["median_all"],
                "best_rate": project[best]["rate"],
                "applies": applies,
                "met": (project[best]["median_all"] <= need / SPEEDUP and project[best]["rate"] == 1.0)
                if applies
                else None,
            }
        if best is not None and theirs:
            best_theirs = min(theirs, key=lambda k: ranking(theirs[k]))
            out["not_behind_psy_taliro"][problem] = {
                "best": best,
                "best_psy_taliro": best_theirs,
                "met": ranking(project[best]) <= ranking(theirs[best_theirs]),
            }
    limit, needed = ATTRACTION_TARGET
    out["attraction_200"] = {
        name: {
            "seeds_within_200": sum(1 for r in s["simulations_found"] if r <= limit),
            "seeds": s["seeds"],
            "met": sum(1 for r in s["simulations_found"] if r <= limit) >= needed if s["seeds"] >= 10 else None,
        }
        for name, s in table.get("attraction", {}).items()
        if name in PROJECT
    }
    return out


def replay(sweep: Sweep, example: Evaluation, folder: Path) -> dict[str, Any]:
    """The counterexample as counterexample.toml, run by ``nlmpc-mj run``; its metrics against the search's row."""
    controller = next(iter(sweep.controllers))
    config = point_config(sweep, controller, example.values)
    assert not isinstance(config, ConfigError), "a point that ran has a valid config"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "counterexample.toml"
    text = experiment_toml(config, f"{sweep.name}_counterexample", f"A counterexample of {sweep.name}.")
    path.write_text(text)
    command = [sys.executable, "-m", "nlmpc_mj.cli", "run", str(path), "--out", str(folder / "run"), "--no-rrd"]
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=600, env={**os.environ, "MUJOCO_GL": "disable"}
    )
    metrics = json.loads((folder / "run" / "metrics.json").read_text())
    compared: dict[str, tuple[Any, Any]] = {
        "status": (example.row.get("status"), metrics.get("status")),
        "final_position_error": (example.row.get("final_position_error"), metrics.get("final_position_error")),
        "integrated_error": (example.row.get("integrated_error"), metrics.get("integrated_error")),
    }
    again = outcome(metrics, pass_bound(sweep)).robustness  # the project's verdict on the replayed metrics.json
    for name in requirement_names(sweep):
        compared[f"robustness.{name}"] = (example.requirements[name], again.get(name))
    same = all(a == b for a, b in compared.values())
    return {
        "exit_status": done.returncode,
        "values": example.values,
        "bit_for_bit": same,
        "compared": {k: [_finite(a), _finite(b)] for k, (a, b) in compared.items()},
    }


def _finite(value: Any) -> Any:
    return str(value) if isinstance(value, float) and not math.isfinite(value) else value


def print_table(table: dict[str, dict[str, dict[str, Any]]], budgets: dict[str, int]) -> None:
    print(
        f"{'problem':20s} {'budget':>6s} {'optimiser':18s} {'rate':>6s} {'median (found)':>15s} {'median (all)':>13s}"
    )
    for problem, rows in table.items():
        for name, s in rows.items():
            found = "-" if s["median_found"] is None else f"{s['median_found']:g}"
            print(
                f"{problem:20s} {budgets[problem]:6d} {name:18s} {s['falsified']:>2d}/{s['seeds']:<3d} "
                f"{found:>15s} {s['median_all']:>13g}"
            )


def _names(text: str, valid: Sequence[str], option: str) -> list[str]:
    names = [n for n in text.split(",") if n]
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise SystemExit(f"error: {option}: unknown {', '.join(unknown)}; valid: {', '.join(valid)}")
    return names


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", default=",".join(PROBLEMS), help="comma-separated (default: all)")
    parser.add_argument("--seeds", type=int, default=10, help="optimiser seeds 0 .. N-1 (default 10)")
    parser.add_argument("--budget", type=int, default=None, help="simulations per seed (default: each problem's)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    parser.add_argument("--optimizers", default=",".join(OPTIMIZERS), help="comma-separated (default: all)")
    parser.add_argument("--json", type=Path, default=None, help="write the results to this JSON file")
    parser.add_argument("--replay", type=Path, default=None, help="replay a counterexample per problem in DIR")
    parser.add_argument("--problems-dir", type=Path, default=PROBLEMS_DIR, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    problems = _names(args.problems, [p.stem for p in sorted(args.problems_dir.glob("*.toml"))], "--problems")
    optimizers = _names(args.optimizers, OPTIMIZERS, "--optimizers")
    if args.seeds < 1 or (args.budget is not None and args.budget < 1) or args.workers < 1:
        raise SystemExit("error: --seeds, --budget and --workers must be >= 1")
    budgets = {p: args.budget or PROBLEMS.get(p, 200) for p in problems}
    load_before = os.getloadavg()
    start = time.perf_counter()
    table: dict[str, dict[str, dict[str, Any]]] = {}
    out: dict[str, Any] = {
        "benchmark": "falsification",
        "command": " ".join(["python benchmarks/falsification.py", *(argv if argv is not None else sys.argv[1:])]),
        "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "cpus": os.cpu_count(),
        "workers": args.workers,
        "seeds": list(range(args.seeds)),
        "provenance": provenance(),
        "problems": {},
    }
    examples: dict[str, tuple[Sweep, Evaluation]] = {}
    with executor(args.workers) as pool:
        for problem in problems:
            sweep = load_sweep(args.problems_dir / f"{problem}.toml")
            space = search_space(sweep)
            entry: dict[str, Any] = {
                "file": f"experiments/falsification/{problem}.toml",
                "controller": next(iter(sweep.controllers)),
                "requirements": requirement_names(sweep),
                "dimensions": space.size,
                "budget": budgets[problem],
                "optimizers": {},
            }
            (nominal,) = evaluation(sweep, entry["controller"], [space.values(space.closest_to_nominal())], pool)
            entry["nominal"] = {"values": nominal.values, "robustness": _finite(nominal.robustness)}
            entry["nominal"]["requirements"] = {k: _finite(v) for k, v in nominal.requirements.items()}
            print(f"{problem}: nominal robustness {nominal.robustness} ({nominal.status})", flush=True)
            table[problem] = {}
            for name in optimizers:
                t = time.perf_counter()
                results = run_optimizer(sweep, space, name, budgets[problem], range(args.seeds), pool, args.workers)
                s = summary(results, budgets[problem])
                table[problem][name] = s
                entry["optimizers"][name] = {
                    **s,
                    "wall_s": round(time.perf_counter() - t, 1),
                    "runs": [r.as_json() for r in results],
                }
                first = next((r.evaluation for r in results if r.evaluation is not None), None)
                if first is not None and problem not in examples:
                    examples[problem] = (sweep, first)
                print(
                    f"{problem} {name}: {s['falsified']}/{s['seeds']} falsified, simulations {s['simulations']} "
                    f"({time.perf_counter() - t:.0f} s)",
                    flush=True,
                )
            out["problems"][problem] = entry
    out["wall_s"] = round(time.perf_counter() - start, 1)
    out["load_average"] = {"before": load_before, "after": os.getloadavg()}
    out["targets"] = targets(table, budgets)
    if args.replay is not None:
        out["replay"] = {p: replay(s, e, args.replay / p) for p, (s, e) in examples.items()}
    print_table(table, budgets)
    print(json.dumps(out["targets"], indent=1))
    if "replay" in out:
        print("replay:", {p: r["bit_for_bit"] for p, r in out["replay"].items()})
    print(f"wall time {out['wall_s']:.0f} s")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
