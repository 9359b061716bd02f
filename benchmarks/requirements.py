"""Requirements' cost: monitoring every formula at the end of a run, against the run's time; and the monitor.

Run: python benchmarks/requirements.py [--repeats N] [--json FILE]

1. Overhead (target: at most 5% of the run's time). For each experiment, pairs taken in turn: the whole
   run_experiment call without requirements, then with four (the issue's two forms, an until and an unbounded
   always), after a warm-up pair (which parses the formulas: parsing is once per process). Reported: the
   medians and the median of the pairs' ratios. fig. 7 is the paper's NLMPC (0.2 s samples), fig. 3 Samson's law
   sampled at the plant's 1 ms step (monitored every 20 ms: nlmpc_mj.requirements.signals.MIN_PERIOD), and
   MuJoCo's fig. 7 adds the plant's own signals.
2. The monitor. Per formula, on fig. 7's and fig. 3's signals: the evaluation time of the NumPy evaluator
   (nlmpc_mj.requirements.stl, which the runs use), of RTAMT's discrete-time offline interpreter (whose semantics
   it implements) and of RTAMT's dense-time one, and how far their robustness values are apart.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.provenance import provenance

TARGET = 0.05
"""The largest share of a run's time that monitoring its requirements may add."""
FORMULAS = {
    "reach": "eventually[0,10](position_error < 0.05)",
    "settle": "always[8,10](position_error < 0.05)",
    "hold": "(abs(heading_error) < 3.2) until[0,5] (position_error < 0.3)",
    "calm": "always(abs(w) <= 3.0)",
}
EXPERIMENTS = ("paper/fig07_exponential", "paper/fig03_samson", "mujoco/fig07_exponential")


def overhead(name: str, repeats: int) -> dict[str, float | int | str]:
    base = load_config(name, ["duration=10.0"])
    required = load_config(name, ["duration=10.0", *(f'requirements.{k}="{v}"' for k, v in FORMULAS.items())])
    run_experiment(base), run_experiment(required)  # warm-up: caches, compiled functions, parsed formulas
    without, with_, ratios = [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        run_experiment(base)
        a = time.perf_counter() - start
        start = time.perf_counter()
        run_experiment(required)
        b = time.perf_counter() - start
        without.append(a), with_.append(b), ratios.append(b / a)
    return {
        "experiment": name,
        "control_dt": base.control_dt,
        "pairs": repeats,
        "without_median_s": float(np.median(without)),
        "with_median_s": float(np.median(with_)),
        "overhead_paired_median": float(np.median(ratios) - 1.0),
    }


def monitors(repeats: int) -> list[dict[str, object]]:
    """Per formula, on the signals of fig. 7 (NLMPC, 51 samples) and fig. 3 (Samson, 501 samples at 20 ms):
    the evaluation time of the NumPy evaluator (used), of RTAMT's discrete-time interpreter (its reference) and
    of RTAMT's dense-time one, and the evaluator's largest difference from RTAMT's discrete-time robustness."""
    import rtamt

    from nlmpc_mj.requirements.signals import monitor_period, run_signals
    from nlmpc_mj.requirements.stl import monitor

    out = []
    for name in EXPERIMENTS[:2]:
        cfg = load_config(name, ["duration=10.0"])
        result = run_experiment(cfg)
        period = monitor_period(cfg.control_dt)
        stride = round(period / cfg.control_dt)
        every = round(period / cfg.plant.timestep)
        commands = np.array(result.control.command)[::stride]
        s = run_signals(cfg.duration, period, every, result.poses, result.refs, commands)
        for key, formula in FORMULAS.items():
            m = monitor(formula, tuple(s), period)
            dense = rtamt.StlDenseTimeSpecification()
            for v in m.signals:
                dense.declare_var(v, "float")
            dense.spec = formula
            dense.parse()
            traces = [[v, [[float(a), float(b)] for a, b in zip(s["t"], s[v], strict=True)]] for v in m.signals]
            times: dict[str, list[float]] = {"numpy": [], "rtamt_discrete": [], "rtamt_dense": []}
            slow = 1 if "until[" in formula and len(s["t"]) > 100 else repeats  # RTAMT's until: seconds each
            for i in range(repeats):
                start = time.perf_counter()
                fast = m.robustness(s)
                times["numpy"].append(time.perf_counter() - start)
                if i < slow:
                    start = time.perf_counter()
                    reference = m.interpreted(s)
                    times["rtamt_discrete"].append(time.perf_counter() - start)
                    start = time.perf_counter()
                    dense_value = dense.evaluate(*traces)[0][1]
                    times["rtamt_dense"].append(time.perf_counter() - start)
            out.append(
                {
                    "experiment": name,
                    "samples": len(s["t"]),
                    "requirement": key,
                    "evaluate_median_ms": {k: 1e3 * float(np.median(v)) for k, v in times.items()},
                    "numpy_minus_rtamt_discrete": abs(fast - reference),
                    "rtamt_dense_minus_discrete": abs(float(dense_value) - reference),
                }
            )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9, help="pairs per experiment (default 9)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    args = parser.parse_args()
    load_before = os.getloadavg()
    out: dict[str, object] = {"target_overhead": TARGET, "formulas": FORMULAS, "overhead": []}
    for name in EXPERIMENTS:
        row = overhead(name, args.repeats)
        out["overhead"].append(row)  # type: ignore[attr-defined]
        ok = "meets" if row["overhead_paired_median"] <= TARGET else "MISSES"  # type: ignore[operator]
        print(
            f"{name}: {row['without_median_s']:.4f} s without, {row['with_median_s']:.4f} s with 4 requirements; "
            f"overhead {100 * row['overhead_paired_median']:+.1f}% (paired median; {ok} the 5% target)"  # type: ignore[operator]
        )
    out["monitors"] = monitors(args.repeats)
    for row in out["monitors"]:  # type: ignore[attr-defined]
        ms = row["evaluate_median_ms"]
        print(
            f"{row['experiment']} {row['requirement']} ({row['samples']} samples): NumPy {ms['numpy']:.3f} ms, "
            f"RTAMT discrete {ms['rtamt_discrete']:.3f} ms, dense {ms['rtamt_dense']:.3f} ms; "
            f"|NumPy - RTAMT| = {row['numpy_minus_rtamt_discrete']:.1e}, |dense - discrete| = "
            f"{row['rtamt_dense_minus_discrete']:.1e}"
        )
    out["provenance"] = provenance()
    out["load_average"] = {"before": load_before, "after": os.getloadavg()}
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
