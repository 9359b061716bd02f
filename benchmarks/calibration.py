"""Calibration's targets (issue 22): parameters recovered from 60 s synthetic logs, the replay gap after
calibration against the noise floor, and the wall time on 2 workers.

Run: python benchmarks/calibration.py [--workers 2] [--json benchmarks/results/calibration.json]

The logs: the TurtleBot3 (turtlebot3_burger) with its left wheel 3% larger, its right one 2% smaller and its
track 5% wider, a 60 s teleop-like drive at 20 Hz (python -m nlmpc_mj.simtoreal.synthetic's, seed 0), pose noise
5 mm / 0.01 rad, with and without encoders (0.001 rad), each with two velocity loops: the nominal one (fast:
its time constant below two sample periods) and a slow one (actuator_kv_scale = 0.05: a time constant of
0.1 s or more). Calibration fits the wheel radii, the track width and kv from the nominal robot, on the workers.

Targets: the radii and the track within 1%; kv within 5% where the loop's time constant is at least twice the
sample period, reported not identifiable otherwise; the 5 s replay gap after calibration at most 1.5 times the
noise floor (the generating robot replayed on the same log: the gap its noise alone makes); a calibration within
60 s on 2 workers.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP
from nlmpc_mj.config.schema import MismatchConfig
from nlmpc_mj.simtoreal.fit import calibrate, workers
from nlmpc_mj.simtoreal.openloop import compile_robot, velocity_time_constant
from nlmpc_mj.simtoreal.parameters import DEFAULT_KEYS
from nlmpc_mj.simtoreal.replay import mean_gap, replay
from nlmpc_mj.simtoreal.residual import Problem
from nlmpc_mj.simtoreal.synthetic import Synthetic, generate

ROBOT = "turtlebot3_burger"
GEOMETRY: dict[str, Any] = {
    "wheel_radius_left_scale": 1.03,
    "wheel_radius_right_scale": 0.98,
    "track_width_scale": 1.05,
}
LOOPS = {"fast (nominal kv)": 1.0, "slow (kv x 0.05)": 0.05}
WINDOW = 4.0
TIMESTEP = DEFAULT_TIMESTEP
"""The physics step [s] of the logs and of the fit: the plant's default, as nlmpc-mj calibrate uses it."""


def case(kv_scale: float, encoders: bool, count: int) -> dict[str, object]:
    """One log calibrated: the figures and whether each target is met."""
    true = MismatchConfig(**GEOMETRY, actuator_kv_scale=kv_scale)
    spec = Synthetic(ROBOT, true, "teleop", 60.0, 20.0, (0.005, 0.01), encoders, 0.001, 0, TIMESTEP)
    log = generate(spec)
    tau = velocity_time_constant(compile_robot(ROBOT, true, TIMESTEP))
    problem = Problem(ROBOT, MismatchConfig(), TIMESTEP, log, WINDOW, DEFAULT_KEYS)
    with workers(count) as pool:
        result = calibrate(problem, pool)
    truth = {**GEOMETRY, "actuator_kv_scale": kv_scale}
    params = {}
    for e in result.estimates:
        error = None if e.value is None else 100.0 * (e.value - truth[e.key]) / truth[e.key]
        params[e.key] = {"true": truth[e.key], "value": e.value, "error_percent": error, "ci95": e.ci95,
                         "identifiable": e.identifiable, "reason": e.reason}  # fmt: skip
    errors = {e.key: None if e.value is None else abs(e.value - truth[e.key]) / truth[e.key] for e in result.estimates}
    geometry_ok = all(errors[k] is not None and errors[k] <= 0.01 for k in GEOMETRY)  # type: ignore[operator]
    kv_error = errors["actuator_kv_scale"]
    kv_ok = kv_error is not None and kv_error <= 0.05 if tau >= 2 * 0.05 else kv_error is None
    floor = mean_gap(replay(log, ROBOT, true, TIMESTEP), 5.0)
    before = mean_gap(replay(log, ROBOT, MismatchConfig(), TIMESTEP), 5.0)
    after = mean_gap(replay(log, ROBOT, result.mismatch, TIMESTEP), 5.0)
    return {
        "encoders": encoders,
        "kv_scale": kv_scale,
        "time_constant": tau,
        "parameters": params,
        "replay_5s_gap_median": {
            "noise_floor": floor,
            "nominal": before,
            "calibrated": after,
            "ratio_to_floor": after / floor,
        },
        "residual_before": result.before,
        "residual_after": result.after,
        "evaluations": result.evaluations,
        "wall_time": result.wall_time,
        "targets": {
            "geometry_within_1_percent": geometry_ok,
            "kv_within_5_percent_or_not_identifiable": kv_ok,
            "gap_at_most_1_5_floor": after <= 1.5 * floor,
            "wall_time_at_most_60_s": result.wall_time <= 60.0,
        },
    }


def _print(name: str, row: dict) -> None:
    print(f"\n{name}: time constant {row['time_constant']:.3f} s, {row['evaluations']} simulations, "
          f"wall time {row['wall_time']:.1f} s")  # fmt: skip
    for key, p in row["parameters"].items():
        value = "not identifiable" if p["value"] is None else f"{p['value']:.4f} ({p['error_percent']:+.2f}%)"
        print(f"  {key:26s} true {p['true']:.4f}  fitted {value}")
    g = row["replay_5s_gap_median"]
    print(f"  5 s replay gap median: floor {g['noise_floor'] * 1e3:.2f} mm, nominal {g['nominal'] * 1e3:.2f} mm, "
          f"calibrated {g['calibrated'] * 1e3:.2f} mm ({g['ratio_to_floor']:.2f} x floor)")  # fmt: skip
    print("  targets: " + ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in row["targets"].items()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    out: dict[str, object] = {
        "robot": ROBOT,
        "timestep": TIMESTEP,
        "workers": args.workers,
        "window": WINDOW,
        "cases": {},
    }
    cases: dict[str, object] = {}
    for loop, kv in LOOPS.items():
        for encoders in (True, False):
            name = f"{loop}, {'with' if encoders else 'without'} encoders"
            row = case(kv, encoders, args.workers)
            _print(name, row)
            cases[name] = row
    out["cases"] = cases
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
