"""Whether each MPC baseline of the robustness study is defined by its controller, not its QP solver.

Run: python benchmarks/qp_independence.py [--json FILE]

Each baseline's nominal run (stabilisation: fig. 7 in MuJoCo; tracking: fig. 11 in MuJoCo, 25 s) is run
on both plants with the two QP solvers, daqp and qrqp, and the closed loops are compared: the largest
pose difference over the run, and each run's integrated errors and solver failures. A baseline whose
closed loop moves with the QP solver measures the solver, and is left out of that study.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.config.experiments import resolve_experiment

FEASIBLE = ['controller.du_max="robot"', 'controller.lateral_accel_max="robot"']
BASELINES = {
    "stabilisation": (
        "mujoco/fig07_exponential",
        {
            "nlmpc_exponential": [],
            "nlmpc_terminal_constraint": ["controller.terminal_constraint=true"],
            "nlmpc_feasible": FEASIBLE,
            "linearised": ['controller.type="linearised"'],
        },
    ),
    "tracking": (
        "mujoco/fig11_tracking_exponential",
        {
            "nlmpc_exponential": [],
            "nlmpc_feasible": FEASIBLE,
            "nlmpc_constant": ["controller.weight_growth=1.0"],
            "linearised": ['controller.type="linearised"', "controller.weight_growth=1.0"],
        },
    ),
}
QP_SOLVERS = ("daqp", "qrqp")


def compare(base: str, overrides: list[str], plant: str) -> dict:
    """The closed loop with each QP solver, and how far apart they end up."""
    runs = {}
    for qp in QP_SOLVERS:
        cfg = load_config(
            resolve_experiment(base), [*overrides, f'plant.type="{plant}"', f'controller.qp_solver="{qp}"']
        )
        runs[qp] = run_experiment(cfg)
    a, b = (runs[q] for q in QP_SOLVERS)
    n = min(len(a.poses), len(b.poses))
    gap = np.abs(a.poses[:n] - b.poses[:n])
    out = {
        "max_position_difference": float(np.max(np.hypot(gap[:, 0], gap[:, 1]))),
        "max_heading_difference": float(np.max(gap[:, 2])),
    }
    for qp, r in runs.items():
        m = r.metrics
        out[qp] = {
            "integrated_error": m["integrated_error"],
            "integrated_position_error": m["integrated_position_error"],
            "final_position_error": m["final_position_error"],
            "solver_failures": m["solver_failures"],
            "status": m["status"],
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()
    results = {}
    print("| base | controller | plant | max position diff [m] | IE daqp | IE qrqp | failures daqp/qrqp |")
    print("|---|---|---|---|---|---|---|")
    for study, (base, controllers) in BASELINES.items():
        for name, overrides in controllers.items():
            for plant in ("kinematic", "mujoco"):
                r = compare(base, overrides, plant)
                results[f"{study}/{name}/{plant}"] = r
                d, q = r["daqp"], r["qrqp"]
                print(
                    f"| {study} | {name} | {plant} | {r['max_position_difference']:.2g} | "
                    f"{d['integrated_error']:.4g} | {q['integrated_error']:.4g} | "
                    f"{d['solver_failures']}/{q['solver_failures']} |",
                    flush=True,
                )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(results, handle, indent=1)


if __name__ == "__main__":
    main()
