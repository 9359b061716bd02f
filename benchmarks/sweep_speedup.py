"""Sweep throughput: a 200-trial Monte Carlo (10 s trials, MuJoCo, no recordings) on 1 and 2 workers.

Run: python benchmarks/sweep_speedup.py [--trials N]

Uses experiments/robustness/montecarlo.toml with the NLMPC (exponential weights) only. Prints the
wall time of each worker count, the speed-up, and trials per second. Worker start-up (spawned
processes importing CasADi and MuJoCo) is included, as a user would see it.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from nlmpc_mj.sweep import executor, read_results, run_sweep
from nlmpc_mj.sweep_config import load_sweep, trials

SWEEP = Path(__file__).resolve().parent.parent / "experiments" / "robustness" / "montecarlo.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    args = parser.parse_args()
    sweep = load_sweep(SWEEP)
    sweep = dataclasses.replace(sweep, controllers={"nlmpc_exponential": {}}, montecarlo_trials=args.trials)
    todo = trials(sweep)
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            results = Path(tmp) / f"results{workers}.csv"
            start = time.perf_counter()
            with executor(workers) as pool:
                run_sweep(sweep, todo, pool, results, "none")
            walls[workers] = time.perf_counter() - start
            rows = read_results(results)
            passed = sum(1 for r in rows if r["passed"] is True)
            print(
                f"{workers} worker(s): {walls[workers]:6.1f} s for {len(rows)} trials "
                f"({len(rows) / walls[workers]:.2f} trials/s), {passed} passed"
            )
    print(f"speed-up 2 vs 1 workers: {walls[1] / walls[2]:.2f}x (target >= 1.8x)")


if __name__ == "__main__":
    main()
