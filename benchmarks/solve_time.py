"""Per-solve time of every NLMPC solver and transcription on the paper's fig07 and fig11.

Run: python benchmarks/solve_time.py [--repeats N] [--json FILE]

Each configuration is run in closed loop on the ideal plant `repeats` times; the per-solve wall
times of all repeats are pooled (a solve is the one call into CasADi plus the status checks).
median / p95 / p99 / max are over the warm-started solves; the first solve of a run is cold (no
previous plan: the initial input held), and is reported apart (median over runs) and in "p99 all".
Printed: build time (controller construction) with a cold compile cache (an empty temporary one),
a warm one (the in-process reuse cleared, but CasADi's plugins already loaded: a new process's first
controller also pays for loading them), and again in the same process (as a sweep's next trial); median /
p95 / p99 / max solve time, solver failures, the closed-loop real-time factor, the largest state
difference against the IPOPT closed loop, and the integrated error (RTI's loss shows there).
Last, the real-time factor of fig. 7 in MuJoCo with the recording on.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.controllers import make_controller
from nlmpc_mj.controllers.nlmpc import clear_prepared
from nlmpc_mj.loggers import NullLogger
from nlmpc_mj.loop import simulate
from nlmpc_mj.plants import make_plant
from nlmpc_mj.references import make_reference

PAPER = Path(__file__).resolve().parent.parent / "experiments" / "paper"
EXPERIMENTS = ["fig07_exponential", "fig11_tracking_exponential"]
SOLVERS = {  # name: overrides
    "ipopt": ['controller.solver="ipopt"'],
    "sqp-qrqp-interp": ['controller.solver="sqp"', 'controller.qp_solver="qrqp"', "controller.jit=false"],
    "sqp-interp": ['controller.solver="sqp"', "controller.jit=false"],
    "sqp": ['controller.solver="sqp"'],  # the default: daqp, compiled
    "rti": ['controller.solver="rti"'],
}
TRANSCRIPTIONS = ["single_shooting", "multiple_shooting"]


def bench(stem: str, solver: str, transcription: str, repeats: int) -> dict[str, object]:
    cfg = load_config(PAPER / f"{stem}.toml", [*SOLVERS[solver], f"controller.transcription={transcription}"])
    baseline_run = run_experiment(
        load_config(PAPER / f"{stem}.toml", [*SOLVERS["ipopt"], f"controller.transcription={transcription}"])
    )
    builds, solves, firsts, rtfs, failures = [], [], [], [], 0
    user_cache = os.environ.get("NLMPC_MJ_CACHE")
    try:
        with tempfile.TemporaryDirectory() as cache:
            os.environ["NLMPC_MJ_CACHE"] = cache
            start = time.perf_counter()
            make_controller(cfg, make_reference(cfg.reference, cfg.duration + 10.0))
            cold = time.perf_counter() - start
    finally:
        if user_cache is None:
            os.environ.pop("NLMPC_MJ_CACHE", None)
        else:
            os.environ["NLMPC_MJ_CACHE"] = user_cache
    make_controller(cfg, make_reference(cfg.reference, cfg.duration + 10.0))  # fill the user's cache
    rebuilds = []
    for _ in range(repeats):
        reference = make_reference(cfg.reference, cfg.duration + 10.0)
        clear_prepared()  # the disk cache warm, the in-process reuse cleared
        start = time.perf_counter()
        make_controller(cfg, reference)
        builds.append(time.perf_counter() - start)
        start = time.perf_counter()
        controller = make_controller(cfg, reference)  # the same config again in this process (a sweep)
        rebuilds.append(time.perf_counter() - start)
        result = simulate(cfg, make_plant(cfg), controller, reference, NullLogger())
        times = [1e3 * r.solve_time for r in result.control.records]
        firsts.append(times[0])  # cold: no previous plan, the initial input held
        solves.extend(times[1:])
        rtfs.append(result.metrics["real_time_factor"])
        failures += result.metrics["solver_failures"]
    s, every = np.array(solves), np.array(solves + firsts)
    ipopt_ie = baseline_run.metrics["integrated_error"]
    return {
        "experiment": stem,
        "solver": solver,
        "transcription": transcription,
        "solves": len(s),
        "build_cold_ms": 1e3 * cold,
        "build_warm_ms": 1e3 * float(np.median(builds)),
        "rebuild_ms": 1e3 * float(np.median(rebuilds)),
        "median_ms": float(np.median(s)),
        "p95_ms": float(np.percentile(s, 95)),
        "p99_ms": float(np.percentile(s, 99)),
        "max_ms": float(np.max(s)),
        "first_solve_ms": float(np.median(firsts)),
        "p99_all_ms": float(np.percentile(every, 99)),
        "failures": failures,
        "real_time_factor": float(np.median(rtfs)),
        "max_state_diff_vs_ipopt": float(np.max(np.abs(result.poses - baseline_run.poses))),
        "integrated_error": float(result.metrics["integrated_error"]),
        "integrated_error_ipopt": float(ipopt_ie),
    }


def mujoco_rtf_with_recording(repeats: int) -> float:
    """Median closed-loop real-time factor of fig. 7 in MuJoCo, recording to a temporary .rrd."""
    from nlmpc_mj.loggers.rerun_logger import RerunLogger, Sink

    cfg = load_config(PAPER.parent / "mujoco" / "fig07_exponential.toml")
    rtfs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            logger = RerunLogger(Sink(save=Path(tmp) / f"r{i}.rrd"))
            rtfs.append(run_experiment(cfg, logger).metrics["real_time_factor"])
    return float(np.median(rtfs))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = parser.parse_args()
    rows = [bench(e, s, t, args.repeats) for e in EXPERIMENTS for s in SOLVERS for t in TRANSCRIPTIONS]
    columns = [
        ("cold ms", "build_cold_ms", ".1f"),
        ("warm ms", "build_warm_ms", ".1f"),
        ("again ms", "rebuild_ms", ".1f"),
        ("median ms", "median_ms", ".3f"),
        ("p95 ms", "p95_ms", ".3f"),
        ("p99 ms", "p99_ms", ".3f"),
        ("max ms", "max_ms", ".3f"),
        ("first ms", "first_solve_ms", ".3f"),
        ("p99 all", "p99_all_ms", ".3f"),
        ("fails", "failures", "d"),
        ("RTF", "real_time_factor", ".1f"),
        ("dx ipopt", "max_state_diff_vs_ipopt", ".1e"),
        ("IE", "integrated_error", ".4f"),
    ]
    print(f"{'experiment':28s} {'solver':16s} {'transcription':18s} " + " ".join(f"{c[0]:>9s}" for c in columns))
    for r in rows:
        cells = " ".join(f"{r[key]:>9{fmt}}" for _, key, fmt in columns)
        print(f"{r['experiment']:28s} {r['solver']:16s} {r['transcription']:18s} {cells}", flush=True)
    rtf = mujoco_rtf_with_recording(args.repeats)
    print(f"fig07 in MuJoCo with the recording, default solver: closed-loop real-time factor {rtf:.1f} (median)")
    default = {r["experiment"]: r for r in rows if r["solver"] == "sqp" and r["transcription"] == "single_shooting"}
    fig07, fig11 = default["fig07_exponential"], default["fig11_tracking_exponential"]
    for name, value, target in [
        ("fig07 median ms", fig07["median_ms"], 0.25),
        ("fig07 p99 ms (warm-started)", fig07["p99_ms"], 1.0),
        ("fig07 p99 ms (all, with the cold first solve)", fig07["p99_all_ms"], 1.0),
        ("fig11 median ms", fig11["median_ms"], 0.5),
    ]:
        print(f"target {name}: {value:.3f} (<= {target}: {'met' if value <= target else 'NOT met'})")
    print(f"target MuJoCo RTF with recording: {rtf:.1f} (>= 100: {'met' if rtf >= 100 else 'NOT met'})")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "mujoco_fig07_rtf_with_recording": rtf}, indent=2) + "\n")


if __name__ == "__main__":
    main()
