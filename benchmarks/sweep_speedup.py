"""Sweep throughput: a 200-trial Monte Carlo (10 s trials, MuJoCo, no recordings) on 1 and 2 workers.

Run: python benchmarks/sweep_speedup.py [--trials N] [--json FILE]

Also the bound of throughput.md's target: workers over the median physics plus solver time of the sweep's own
trials (results.csv's physics_time + solver_time), and the ratio to it.

Uses experiments/robustness/montecarlo.toml with the NLMPC (exponential weights) only, one replicate
per draw and no initial-pose perturbation (whatever the file asks), so that figures stay comparable
across versions of the file. Prints, for
each worker count, the wall time, trials per second, and the physics bound measured in the same run:
``workers / (STEPS x the time of one bare step)``, STEPS being a trial's physics steps (the nominal
config's duration over its plant.timestep: 10,000 at the 1 ms default), a step timed on the nominal scene
(fig. 7's plant, its command held at [0.5 m/s, 0.5 rad/s]) with a plain mj_step loop and with one
mujoco.rollout call of STEPS steps, the faster of the two, before and after the sweeps. Worker start-up (spawned
processes importing CasADi and MuJoCo) is included, as a user would see it.

The per-trial split comes from the first ``--split-trials`` trials of the same sweep run in this
process: load_config, then run_experiment, whose metrics' ``time_split`` divides the closed loop into
physics (of which MuJoCo's own stepping), solver and other; the rest of run_experiment is building the
controller and the plant and computing the metrics. What a sweep spends per trial beyond that (core
seconds per trial minus the in-process total) is process start-up, task hand-off and results.csv. The
sweep's own trials' closed-loop split (results.csv's physics_time, solver_time and other_time) is
printed too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.plants.mujoco_plant import MujocoPlant
from nlmpc_mj.robustness.runner import executor, read_results, run_sweep
from nlmpc_mj.robustness.spec import load_sweep, trials

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "experiments" / "robustness" / "montecarlo.toml"
NOMINAL = ROOT / "experiments" / "mujoco" / "fig07_exponential.toml"
_NOMINAL_CONFIG = load_config(NOMINAL)
STEPS = round(_NOMINAL_CONFIG.duration / _NOMINAL_CONFIG.plant.timestep)
"""Physics steps of one trial: the nominal config's duration over its plant.timestep."""
_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


def bare_step_times(repeats: int) -> dict[str, list[float]]:
    """Seconds per physics step of the nominal scene: a Python loop of mj_step, and one rollout call."""
    out: dict[str, list[float]] = {"mj_step": [], "rollout": []}
    for _ in range(repeats):
        plant = MujocoPlant(load_config(NOMINAL))
        plant.apply(np.array([0.5, 0.5]))
        m, d = plant.model, plant.data
        start = time.perf_counter()
        for _ in range(STEPS):
            mujoco.mj_step(m, d)
        out["mj_step"].append((time.perf_counter() - start) / STEPS)
        plant = MujocoPlant(load_config(NOMINAL))
        plant.apply(np.array([0.5, 0.5]))
        m, d = plant.model, plant.data
        state = np.empty((1, mujoco.mj_stateSize(m, _SPEC)))
        mujoco.mj_getState(m, d, state[0], _SPEC)
        control = np.tile(d.ctrl, (1, STEPS, 1))
        states = np.empty((1, STEPS, state.shape[1]))
        with rollout.Rollout(nthread=0) as runner:
            start = time.perf_counter()
            runner.rollout(m, d, state, control, state=states, nstep=STEPS, initial_warmstart=d.qacc_warmstart[None])
            out["rollout"].append((time.perf_counter() - start) / STEPS)
    return out


def in_process_split(sweep, todo) -> dict[str, float]:
    """Median milliseconds per trial of each part, over ``todo`` run one after another in this process."""
    parts: dict[str, list[float]] = {}
    run_experiment(todo[0].config(sweep))  # imports, compile cache, plugins
    for trial in todo:
        start = time.perf_counter()
        cfg = trial.config(sweep)  # the typed variant a sweep makes in its parent
        loaded = time.perf_counter()
        metrics = run_experiment(cfg).metrics
        done = time.perf_counter()
        split = metrics.get("time_split") or {}
        row = {
            "load_config": loaded - start,
            "build_and_metrics": (done - loaded) - metrics["wall_time"],
            "loop": metrics["wall_time"],
            **{f"loop_{k}": v for k, v in split.items()},
            "total": done - start,
        }
        for key, value in row.items():
            parts.setdefault(key, []).append(1e3 * value)
    return {key: statistics.median(values) for key, values in parts.items()}


def _medians(rows: list[dict], columns: tuple[str, ...]) -> dict[str, float]:
    """Median milliseconds per trial of each results.csv time column that the rows fill."""
    out = {}
    for column in columns:
        values = [1e3 * r[column] for r in rows if isinstance(r.get(column), float)]
        if values:
            out[column] = statistics.median(values)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--split-trials", type=int, default=20, help="trials run in-process for the split")
    parser.add_argument("--bound-repeats", type=int, default=5, help="bare-physics timings before and after")
    parser.add_argument("--json", type=Path, help="write every figure to this file")
    args = parser.parse_args()
    sweep = load_sweep(SWEEP)
    sweep = dataclasses.replace(
        sweep, controllers={"nlmpc_exponential": {}}, montecarlo_trials=args.trials, replicates=1, replicate=None
    )
    todo = trials(sweep)
    steps = bare_step_times(args.bound_repeats)
    report: dict = {"trials": len(todo), "steps_per_trial": STEPS, "workers": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            results = Path(tmp) / f"results{workers}.csv"
            start = time.perf_counter()
            with executor(workers) as pool:
                run_sweep(sweep, todo, pool, results, "none")
            wall = time.perf_counter() - start
            rows = read_results(results)
            report["workers"][workers] = {
                "wall_s": wall,
                "trials_per_s": len(rows) / wall,
                "core_ms_per_trial": 1e3 * workers * wall / len(rows),
                "passed": sum(1 for r in rows if r["passed"] is True),
                "completed": len(rows),
                "loop_ms": _medians(rows, ("wall_time", "physics_time", "solver_time", "other_time")),
                "physics_plus_solver_ms": statistics.median(
                    1e3 * (r["physics_time"] + r["solver_time"])
                    for r in rows
                    if isinstance(r.get("physics_time"), float) and isinstance(r.get("solver_time"), float)
                ),
            }
    for key, values in bare_step_times(args.bound_repeats).items():
        steps[key] += values
    split = in_process_split(sweep, todo[: args.split_trials])
    step = min(statistics.median(v) for v in steps.values())
    report["bare_step_us"] = {k: 1e6 * statistics.median(v) for k, v in steps.items()}
    report["bare_step_us_all"] = {k: [1e6 * x for x in v] for k, v in steps.items()}
    report["split_ms"] = split
    print(
        f"bare physics of the nominal scene: mj_step {report['bare_step_us']['mj_step']:.2f} us, rollout "
        f"{report['bare_step_us']['rollout']:.2f} us per step (medians of {len(steps['mj_step'])}); "
        f"a trial's {STEPS} steps: {1e3 * STEPS * step:.1f} ms"
    )
    for workers, w in report["workers"].items():
        w["physics_bound_trials_per_s"] = workers / (STEPS * step)
        w["ratio_to_bound"] = w["trials_per_s"] / w["physics_bound_trials_per_s"]
        print(
            f"{workers} worker(s): {w['wall_s']:6.2f} s for {w['completed']} trials ({w['trials_per_s']:.2f} trials/s, "
            f"{w['passed']} passed); physics bound {w['physics_bound_trials_per_s']:.1f} trials/s, "
            f"ratio {w['ratio_to_bound']:.2f}; {w['core_ms_per_trial']:.1f} core-ms per trial"
        )
    for workers, w in report["workers"].items():
        # the bound of issue 21: workers over the median physics plus solver time of a trial, in the same run
        w["physics_solver_bound_trials_per_s"] = workers / (1e-3 * w["physics_plus_solver_ms"])
        w["ratio_to_physics_solver_bound"] = w["trials_per_s"] / w["physics_solver_bound_trials_per_s"]
        print(
            f"{workers} worker(s): physics + solver {w['physics_plus_solver_ms']:.1f} ms per trial (median): bound "
            f"{w['physics_solver_bound_trials_per_s']:.1f} trials/s, ratio {w['ratio_to_physics_solver_bound']:.2f}"
        )
    speedup = report["workers"][1]["wall_s"] / report["workers"][2]["wall_s"]
    report["speedup_2_vs_1"] = speedup
    print(f"speed-up 2 vs 1 workers: {speedup:.2f}x")
    s = split
    print(
        f"per trial, in-process medians of {min(args.split_trials, len(todo))} trials [ms]: "
        f"total {s['total']:.1f} = load_config {s['load_config']:.1f} + build and metrics "
        f"{s['build_and_metrics']:.1f} + closed loop {s['loop']:.1f}"
    )
    if "loop_physics" in s:  # time_split in the metrics
        stepping = s.get("loop_physics_step", float("nan"))
        print(
            f"  closed loop: physics {s['loop_physics']:.1f} (MuJoCo stepping {stepping:.1f}, plant bookkeeping "
            f"{s['loop_physics'] - stepping:.1f}), solver {s['loop_solver']:.1f}, other {s['loop_other']:.1f}"
        )
    for workers, w in report["workers"].items():
        w["outside_trials_ms"] = w["core_ms_per_trial"] - s["total"]
        loop = w["loop_ms"]
        in_sweep = (
            f"; its trials' closed loops (results.csv medians): {loop['wall_time']:.1f} = physics "
            f"{loop['physics_time']:.1f} + solver {loop['solver_time']:.1f} + other {loop['other_time']:.1f}"
            if "physics_time" in loop
            else ""
        )
        print(
            f"  {workers} worker(s): {w['core_ms_per_trial']:.1f} core-ms per trial, of which "
            f"{w['outside_trials_ms']:.1f} beyond the in-process trial (start-up, hand-off, results.csv){in_sweep}"
        )
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
