"""MuJoCo plant cost: physics time per step, and the closed-loop real-time factor of fig. 7 in MuJoCo.

Run: python benchmarks/mujoco_plant.py [--repeats N]

Prints medians over repeats: raw mj_step time, the plant's advance() time per step (physics plus
the per-step state copies and the per-interval metrics), and the real-time factor (simulated seconds
per wall second) of experiments/mujoco/fig07_exponential.toml with no logging.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.plants.mujoco_plant import MujocoPlant

FIG07 = Path(__file__).resolve().parent.parent / "experiments" / "mujoco" / "fig07_exponential.toml"


def per_step(repeats: int, steps: int = 5000) -> tuple[float, float]:
    raw, plant_steps = [], []
    for _ in range(repeats):
        plant = MujocoPlant(load_config(FIG07))
        plant.apply(np.array([0.5, 0.5]))
        start = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(plant.model, plant.data)
        raw.append((time.perf_counter() - start) / steps)
        plant = MujocoPlant(load_config(FIG07))
        plant.apply(np.array([0.5, 0.5]))
        start = time.perf_counter()
        for _ in range(steps // 100):
            plant.advance(100)
        plant_steps.append((time.perf_counter() - start) / steps)
    return float(np.median(raw)), float(np.median(plant_steps))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    raw, plant = per_step(args.repeats)
    step = load_config(FIG07).plant.timestep
    print(f"mj_step:               {1e6 * raw:7.2f} us per step (timestep {1e3 * step:g} ms)")
    print(f"plant advance():       {1e6 * plant:7.2f} us per step")
    rtfs = [run_experiment(load_config(FIG07)).metrics["real_time_factor"] for _ in range(args.repeats)]
    print(f"fig07 in MuJoCo, RTF:  median {np.median(rtfs):.1f}  (min {min(rtfs):.1f}, max {max(rtfs):.1f})")


if __name__ == "__main__":
    main()
