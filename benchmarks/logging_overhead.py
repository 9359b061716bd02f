"""Rerun logging overhead: fig. 7 (10 s) and fig. 11 (25 s) in MuJoCo with and without the recording.

Run: python benchmarks/logging_overhead.py [--repeats N]

Alternates runs without and with a recording (to a temporary .rrd). For each it prints the median of
two wall times: the whole run_experiment call (building plant and controller, the recording's set-up,
the loop, and the final flush and close of the recording), and the closed loop alone (metrics.json's
wall_time, from which real_time_factor is computed).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.loggers.rerun_logger import RerunLogger, Sink

MUJOCO = Path(__file__).resolve().parent.parent / "experiments" / "mujoco"
EXPERIMENTS = [MUJOCO / "fig07_exponential.toml", MUJOCO / "fig11_tracking_exponential.toml"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    for path in EXPERIMENTS:
        report(load_config(path), args.repeats)
    print("  targets: overhead <= 25% of the unlogged run time, RTF >= 50 with the recording")


def report(cfg, repeats: int) -> None:
    plain, logged = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            plain.append(timed(lambda: run_experiment(cfg)))
            logger = RerunLogger(Sink(save=Path(tmp) / f"run{i}.rrd"))
            logged.append(timed(lambda logger=logger: run_experiment(cfg, logger)))
    print(f"{cfg.name}, {cfg.duration:.0f} s simulated, {repeats} runs each (medians)")
    for name, column in (("whole call", 0), ("closed loop", 1)):
        a = float(np.median([r[column] for r in plain]))
        b = float(np.median([r[column] for r in logged]))
        print(
            f"  {name:11s}: without {1e3 * a:6.1f} ms (RTF {cfg.duration / a:6.1f}), with recording "
            f"{1e3 * b:6.1f} ms (RTF {cfg.duration / b:6.1f}), overhead {100 * (b / a - 1):5.1f}%"
        )


def timed(run) -> tuple[float, float]:
    """(whole-call wall time, closed-loop wall time) in [s]."""
    start = time.perf_counter()
    result = run()
    return time.perf_counter() - start, float(result.metrics["wall_time"])


if __name__ == "__main__":
    main()
