"""Rerun logging overhead: fig. 7 (10 s) and fig. 11 (25 s) in MuJoCo with and without the recording.

Run: python benchmarks/logging_overhead.py [--repeats N] [--json FILE] [--note TEXT]

Alternates runs without and with a recording (to a temporary .rrd). For each it prints the median of
two wall times: the whole run_experiment call (building plant and controller, the recording's set-up,
the loop, and the final flush and close of the recording), and the closed loop alone (metrics.json's
wall_time, from which real_time_factor is computed). The overhead is the ratio of the medians minus 1;
"paired" is the median of the ratios of each run with a recording to the run without one just before
it (the machine's load drifts less within a pair). Target: the whole call's overhead <= 25% on fig. 7.
--json writes the figures, with the provenance of the run (versions, commit, platform).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.loggers.rerun_logger import RerunLogger, Sink
from nlmpc_mj.provenance import provenance

MUJOCO = Path(__file__).resolve().parent.parent / "experiments" / "mujoco"
EXPERIMENTS = [MUJOCO / "fig07_exponential.toml", MUJOCO / "fig11_tracking_exponential.toml"]
TARGET = 0.25
"""The largest overhead of the whole call the recording may add on fig. 7."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    parser.add_argument("--note", default="", help="a note stored in the JSON (e.g. which code was measured)")
    args = parser.parse_args()
    results = [report(load_config(path), args.repeats) for path in EXPERIMENTS]
    print(f"  targets: overhead <= {TARGET:.0%} of the unlogged run time, RTF >= 50 with the recording")
    if args.json is not None:
        out = {
            "benchmark": "logging_overhead",
            "command": f"python benchmarks/logging_overhead.py --repeats {args.repeats}",
            "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "cpus": os.cpu_count(),
            "load_average": os.getloadavg(),
            "note": args.note,
            "provenance": provenance(),
            "target_overhead": TARGET,
            "experiments": results,
        }
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


def report(cfg, repeats: int) -> dict:
    plain, logged = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            plain.append(timed(lambda: run_experiment(cfg)))
            logger = RerunLogger(Sink(save=Path(tmp) / f"run{i}.rrd"))
            logged.append(timed(lambda logger=logger: run_experiment(cfg, logger)))
    print(f"{cfg.name}, {cfg.duration:.0f} s simulated, {repeats} runs each (medians)")
    out: dict = {"name": cfg.name, "simulated_s": cfg.duration, "repeats": repeats}
    for name, column in (("whole call", 0), ("closed loop", 1)):
        a = float(np.median([r[column] for r in plain]))
        b = float(np.median([r[column] for r in logged]))
        paired = float(np.median([q[column] / p[column] for p, q in zip(plain, logged, strict=True)])) - 1
        print(
            f"  {name:11s}: without {1e3 * a:6.1f} ms (RTF {cfg.duration / a:6.1f}), with recording "
            f"{1e3 * b:6.1f} ms (RTF {cfg.duration / b:6.1f}), overhead {100 * (b / a - 1):5.1f}% "
            f"(paired {100 * paired:5.1f}%, {1e3 * (b - a):5.1f} ms)"
        )
        out[name.replace(" ", "_")] = {
            "without_ms": 1e3 * a,
            "with_ms": 1e3 * b,
            "overhead": b / a - 1,
            "overhead_paired": paired,
            "added_ms": 1e3 * (b - a),
            "rtf_without": cfg.duration / a,
            "rtf_with": cfg.duration / b,
            "runs_without_ms": [1e3 * r[column] for r in plain],
            "runs_with_ms": [1e3 * r[column] for r in logged],
        }
    return out


def timed(run) -> tuple[float, float]:
    """(whole-call wall time, closed-loop wall time) in [s]."""
    start = time.perf_counter()
    result = run()
    return time.perf_counter() - start, float(result.metrics["wall_time"])


if __name__ == "__main__":
    main()
