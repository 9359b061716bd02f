"""Per-solve time of every NLMPC solver and transcription on the paper's fig07 and fig11.

Run: python benchmarks/solve_time.py [--repeats N] [--json FILE]

Each configuration is run in closed loop on the ideal plant `repeats` times; the per-solve wall
times of all repeats are pooled. Printed: build time (controller construction, median over
repeats), median / p95 / max solve time, solver failures, and the closed-loop real-time factor.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from nlmpc_mj import load_config
from nlmpc_mj.controllers import make_controller
from nlmpc_mj.loggers import NullLogger
from nlmpc_mj.loop import simulate
from nlmpc_mj.plants import make_plant
from nlmpc_mj.references import make_reference

PAPER = Path(__file__).resolve().parent.parent / "experiments" / "paper"
EXPERIMENTS = ["fig07_exponential", "fig11_tracking_exponential"]
SOLVERS = ["ipopt", "sqp"]
TRANSCRIPTIONS = ["single_shooting", "multiple_shooting"]


def bench(stem: str, solver: str, transcription: str, repeats: int) -> dict[str, object]:
    cfg = load_config(
        PAPER / f"{stem}.toml", [f"controller.solver={solver}", f"controller.transcription={transcription}"]
    )
    builds, solves, rtfs, failures = [], [], [], 0
    for _ in range(repeats):
        reference = make_reference(cfg.reference, cfg.duration + 10.0)
        start = time.perf_counter()
        controller = make_controller(cfg, reference)
        builds.append(time.perf_counter() - start)
        result = simulate(cfg, make_plant(cfg), controller, reference, NullLogger())
        solves.extend(1e3 * r.solve_time for r in result.control.records)
        rtfs.append(result.metrics["real_time_factor"])
        failures += result.metrics["solver_failures"]
    s = np.array(solves)
    return {
        "experiment": stem,
        "solver": solver,
        "transcription": transcription,
        "solves": len(s),
        "build_ms": 1e3 * float(np.median(builds)),
        "median_ms": float(np.median(s)),
        "p95_ms": float(np.percentile(s, 95)),
        "p99_ms": float(np.percentile(s, 99)),
        "max_ms": float(np.max(s)),
        "failures": failures,
        "real_time_factor": float(np.median(rtfs)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = parser.parse_args()
    rows = [bench(e, s, t, args.repeats) for e in EXPERIMENTS for s in SOLVERS for t in TRANSCRIPTIONS]
    columns = [
        ("build ms", "build_ms", ".1f"),
        ("median ms", "median_ms", ".3f"),
        ("p95 ms", "p95_ms", ".3f"),
        ("p99 ms", "p99_ms", ".3f"),
        ("max ms", "max_ms", ".3f"),
        ("fails", "failures", "d"),
        ("RTF", "real_time_factor", ".1f"),
    ]
    print(f"{'experiment':28s} {'solver':6s} {'transcription':18s} " + " ".join(f"{c[0]:>10s}" for c in columns))
    for r in rows:
        cells = " ".join(f"{r[key]:>10{fmt}}" for _, key, fmt in columns)
        print(f"{r['experiment']:28s} {r['solver']:6s} {r['transcription']:18s} {cells}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
