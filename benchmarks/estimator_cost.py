"""Per-sample cost of the estimators: the EKF and the MHE (predict + correct) on a fig. 7-like stream.

Run: python benchmarks/estimator_cost.py [--repeats N] [--json FILE] [--note TEXT] [--solvers] [--timestep H]

The stream: the commands of fig. 7 in MuJoCo (10 s, dt 0.2 s; one closed-loop run), each held for dt / h plant
steps of the plant's default step h (DEFAULT_TIMESTEP: 200 steps of 1 ms); the wheel increments those commands
give (drive.wheel_increments, the nominal geometry), the true pose by odometry.integrate on a robot with a 10%
larger right wheel, the encoders read with 0.1 rad/s of noise and summed into two arcs per sample (the
observer's SETTLE_TIME, 20 ms, and the rest: 20 and 180 steps, as the observer splits a sample when a command
starts to apply and when the wheels have caught up), and the pose measured with the noise of the issue's case,
[0.005, 0.005, 0.01]. Each estimator's default settings with horizon 10, estimating the pose
alone or with the three scales. --timestep H holds the same commands for dt / H steps of H (the arcs' sums, so
the estimators' work per sample, do not depend on it).

Each repeat runs a fresh EKF and a fresh MHE side by side on the stream, sample by sample (which one goes
first alternates), and times each one's predict + correct. Printed, per case: the median and 95th percentile
over all samples of all repeats, and the paired ratio MHE / EKF (the median over samples of the ratio of the
two times of the same sample: the machine's load drifts less within a sample than between runs). Before the
timed repeats one untimed run per case builds the MHE's solver (and compiles it, once per machine). The load
average is recorded with the figures: on a shared machine the absolute times move with it, the ratio less.
Targets (issue 11): EKF <= 0.05 ms, MHE <= 1 ms median per sample.

--solvers also compares the MHE's solver settings with the three scales, at horizons 10 and 20: the QP solver
qrqp (the default) and daqp, compiled, and qrqp interpreted, one MHE each, side by side sample by sample
(the order rotating), with the median per-sample time of each and the largest difference of its final
estimate from the default's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from nlmpc_mj import load_config, robot, run_experiment
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP
from nlmpc_mj.config.schema import ESTIMATED_PARAMETERS, MheConfig
from nlmpc_mj.drive import wheel_increments
from nlmpc_mj.estimation.ekf import Ekf
from nlmpc_mj.estimation.mhe import Mhe
from nlmpc_mj.estimation.observer import SETTLE_TIME
from nlmpc_mj.estimation.odometry import integrate, pieces
from nlmpc_mj.provenance import provenance

WHEEL_RADIUS = robot.describe().wheel_radius
TRACK_WIDTH = robot.describe().track_width
"""The default robot's nominal wheel radius and track width [m]."""

FIG07 = Path(__file__).resolve().parent.parent / "experiments" / "mujoco" / "fig07_exponential.toml"
TIMESTEP = DEFAULT_TIMESTEP
"""The plant step [s] of the stream (--timestep's default): the MuJoCo plant's default, at which fig. 7's commands
are computed."""
TRUTH = np.array([1.0, 1.1, 1.0])
ENCODER_STD = 0.1
SENSOR_STD = np.array([0.005, 0.005, 0.01])
CASES = {"pose": (), "pose + 3 scales": ESTIMATED_PARAMETERS}
TARGETS_MS = {"ekf": 0.05, "mhe": 1.0}


def stream(h: float = TIMESTEP, seed: int = 0) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """The first pose and, per sample, (arcs' wheel sums (2, 2), their steps (2,), measured pose), at plant step
    ``h`` [s]; the second arc starts the observer's SETTLE_TIME after the command."""
    cfg = load_config(FIG07)
    result = run_experiment(cfg)
    commands = np.array(result.control.command)
    per_sample = round(cfg.controller.dt / h)
    settle = max(1, round(SETTLE_TIME / h))  # as the observer splits a sample
    rng = np.random.default_rng(seed)
    pose = np.array(cfg.initial_state, dtype=float)
    first = pose + rng.normal(0.0, 1.0, 3) * SENSOR_STD
    samples = []
    for command in commands:
        inc = wheel_increments(np.repeat(command[None], per_sample, axis=0), WHEEL_RADIUS, TRACK_WIDTH, h)
        pose = integrate(pose, pieces(inc, [settle]), TRUTH, WHEEL_RADIUS, TRACK_WIDTH).pose
        read = inc + rng.normal(0.0, ENCODER_STD * h, inc.shape)
        measured = pose + rng.normal(0.0, 1.0, 3) * SENSOR_STD
        samples.append((pieces(read, [settle]), np.array([settle, per_sample - settle]), measured))
    return first, samples


def run_pair(cfg: MheConfig, h: float, first: np.ndarray, samples: list) -> dict:
    """A fresh EKF and MHE on the stream, side by side: each sample's time [ms] per filter, and the MHE's
    failures and iterations."""
    filters = {
        "ekf": Ekf(cfg, WHEEL_RADIUS, TRACK_WIDTH, h, first),
        "mhe": Mhe(cfg, WHEEL_RADIUS, TRACK_WIDTH, h, first),
    }
    times: dict[str, list[float]] = {"ekf": [], "mhe": []}
    iterations = []
    for k, (sums, steps, measured) in enumerate(samples):
        order = ("ekf", "mhe") if k % 2 == 0 else ("mhe", "ekf")
        for name in order:
            f = filters[name]
            start = time.perf_counter()
            f.predict(sums, steps)
            f.correct(measured)
            times[name].append(1e3 * (time.perf_counter() - start))
        iterations.append(filters["mhe"].iterations)
    mhe = filters["mhe"]
    assert isinstance(mhe, Mhe)
    return {"times": times, "failures": mhe.failures, "iterations": iterations, "scales": mhe.scales.tolist()}


def run_ekf_alone(cfg: MheConfig, h: float, first: np.ndarray, samples: list) -> list[float]:
    """Each sample's time [ms] of an EKF run on its own (nothing between its samples to evict its data from the
    caches, as the MHE's solve does in run_pair)."""
    ekf = Ekf(cfg, WHEEL_RADIUS, TRACK_WIDTH, h, first)
    times = []
    for sums, steps, measured in samples:
        start = time.perf_counter()
        ekf.predict(sums, steps)
        ekf.correct(measured)
        times.append(1e3 * (time.perf_counter() - start))
    return times


SOLVERS = {"qrqp, compiled": ("qrqp", True), "daqp, compiled": ("daqp", True), "qrqp, interpreted": ("qrqp", False)}


def compare_solvers(h: float, first: np.ndarray, samples: list, repeats: int) -> dict:
    """Per horizon, each solver setting's median per-sample time [ms] and its final estimate's largest
    difference from the default's, one MHE per setting side by side (after one untimed repeat)."""
    out = {}
    for horizon in (10, 20):
        cfg = MheConfig(horizon=horizon, encoder_std=ENCODER_STD, estimate=ESTIMATED_PARAMETERS)
        times: dict[str, list[float]] = {name: [] for name in SOLVERS}
        gaps = dict.fromkeys(SOLVERS, 0.0)
        for repeat in range(repeats + 1):
            filters = {
                name: Mhe(cfg, WHEEL_RADIUS, TRACK_WIDTH, h, first, qp_solver=qp, jit=jit)
                for name, (qp, jit) in SOLVERS.items()
            }
            names = list(SOLVERS)
            for k, (sums, steps, measured) in enumerate(samples):
                for name in names[k % 3 :] + names[: k % 3]:
                    start = time.perf_counter()
                    filters[name].predict(sums, steps)
                    filters[name].correct(measured)
                    if repeat:
                        times[name].append(1e3 * (time.perf_counter() - start))
            default = filters[names[0]].x
            for name, f in filters.items():
                gaps[name] = max(gaps[name], float(np.abs(f.x - default).max()))
        out[str(horizon)] = {
            name: {"median_ms": float(np.median(times[name])), "max_estimate_difference": gaps[name]}
            for name in SOLVERS
        }
        cells = ", ".join(f"{name} {float(np.median(times[name])):.3f} ms (gap {gaps[name]:.1e})" for name in SOLVERS)
        print(f"  MHE solvers, 3 scales, horizon {horizon}: {cells}", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    parser.add_argument("--note", default="", help="a note stored in the JSON (e.g. which code was measured)")
    parser.add_argument("--solvers", action="store_true", help="also compare the MHE's QP solvers and jit")
    parser.add_argument(
        "--timestep", type=float, default=TIMESTEP, help=f"the stream's plant step [s] (default {TIMESTEP})"
    )
    args = parser.parse_args()
    first, samples = stream(args.timestep)
    load_before = os.getloadavg()
    results = {}
    print(f"{len(samples)} samples of 0.2 s, {args.repeats} repeats; per-sample predict + correct [ms]")
    for case, estimate in CASES.items():
        cfg = MheConfig(horizon=10, encoder_std=ENCODER_STD, estimate=tuple(estimate))
        run_pair(cfg, args.timestep, first, samples)  # untimed: builds (or compiles) the MHE's solver
        runs = [run_pair(cfg, args.timestep, first, samples) for _ in range(args.repeats)]
        ekf = np.concatenate([r["times"]["ekf"] for r in runs])
        mhe = np.concatenate([r["times"]["mhe"] for r in runs])
        ratio = float(np.median(mhe / ekf))
        alone = np.concatenate([run_ekf_alone(cfg, args.timestep, first, samples) for _ in range(args.repeats)])
        iterations = np.concatenate([r["iterations"] for r in runs])
        out = {
            "estimate": list(estimate),
            "ekf_median_ms": float(np.median(ekf)),
            "ekf_p95_ms": float(np.percentile(ekf, 95)),
            "ekf_alone_median_ms": float(np.median(alone)),
            "mhe_median_ms": float(np.median(mhe)),
            "mhe_p95_ms": float(np.percentile(mhe, 95)),
            "ratio_mhe_ekf_paired": ratio,
            "mhe_failures": int(sum(r["failures"] for r in runs)),
            "mhe_iterations_median": float(np.median(iterations)),
            "mhe_iterations_max": int(iterations.max()),
            "mhe_final_scales": runs[-1]["scales"],
            "samples": len(ekf),
        }
        results[case] = out
        print(
            f"  {case:16s}: EKF median {out['ekf_median_ms']:.3f} (p95 {out['ekf_p95_ms']:.3f}; alone "
            f"{out['ekf_alone_median_ms']:.3f}), "
            f"MHE median {out['mhe_median_ms']:.3f} (p95 {out['mhe_p95_ms']:.3f}), "
            f"paired MHE/EKF {ratio:.1f}, MHE iterations median {out['mhe_iterations_median']:.0f} "
            f"(max {out['mhe_iterations_max']}), failures {out['mhe_failures']}",
            flush=True,
        )
    solvers = compare_solvers(args.timestep, first, samples, args.repeats) if args.solvers else None
    load_after = os.getloadavg()
    uptime = subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    print(f"  load average before {load_before[0]:.2f}, after {load_after[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"  targets: EKF <= {TARGETS_MS['ekf']} ms, MHE <= {TARGETS_MS['mhe']} ms median")
    if args.json is not None:
        doc = {
            "benchmark": "estimator_cost",
            "command": f"python benchmarks/estimator_cost.py --repeats {args.repeats} --timestep {args.timestep}",
            "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "cpus": os.cpu_count(),
            "load_average_before": load_before,
            "load_average_after": load_after,
            "uptime": uptime,
            "note": args.note,
            "provenance": provenance(),
            "targets_ms": TARGETS_MS,
            "stream": {
                "samples": len(samples),
                "dt": 0.2,
                "timestep": args.timestep,
                "horizon": 10,
                "truth": TRUTH.tolist(),
            },
            "cases": results,
            "solvers": solvers,
        }
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
