"""Robustness in CI: the kinematic-model NLMPC (exponential weights) on the MuJoCo robot meets the pass
criterion across a stated mismatch envelope, and fails outside it.

Pass criterion: the run completes (no tipping, no physics failure) with final position error <= 0.05 m
after fig. 7's 10 s. Thresholds come from measured runs, noted beside each case.
"""

from pathlib import Path

import numpy as np
import pytest

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.sweep_config import PassCriterion

FIG07 = Path(__file__).resolve().parents[2] / "experiments" / "mujoco" / "fig07_exponential.toml"
CRITERION = PassCriterion(0.05)
M = "plant.mismatch."
KV_HALF_SAMPLE = 0.125
"""kv scale at which the chassis speed's time constant is dt/2 = 0.1 s (nominal 14 ms; measured 0.11 s at 0.1)."""

ENVELOPE = {
    "left radius -10%": [f"{M}wheel_radius_left_scale=0.9"],
    "left radius +10%": [f"{M}wheel_radius_left_scale=1.1"],
    "right radius -10%": [f"{M}wheel_radius_right_scale=0.9"],
    "right radius +10%": [f"{M}wheel_radius_right_scale=1.1"],
    "track width -20%": [f"{M}track_width_scale=0.8"],
    "track width +20%": [f"{M}track_width_scale=1.2"],
    "kv: wheel time constant dt/2": [f"{M}actuator_kv_scale={KV_HALF_SAMPLE}"],
    "mass x2": [f"{M}chassis_mass_scale=2.0"],
    "sensor noise": [f"{M}sensor_noise_std=[0.005, 0.005, 0.01]"],
    # One full sample (0.2 s) of computation delay fails (final error 0.30 m, measured), so the envelope
    # stops at half a sample; the full sample is in OUTSIDE.
    "computation delay of half a sample": [f"{M}computation_delay=0.1"],
    "computation delay measured (solve wall time)": [f'{M}computation_delay="measured"'],
}
CORNERS = {
    f"{M}wheel_radius_left_scale": (0.9, 1.1),
    f"{M}wheel_radius_right_scale": (0.9, 1.1),
    f"{M}track_width_scale": (0.8, 1.2),
    f"{M}actuator_kv_scale": (KV_HALF_SAMPLE, 1.0),
    f"{M}chassis_mass_scale": (1.0, 2.0),
}
CORNER_TRIALS = 12
CORNER_SUCCESS = 8 / 12
"""Measured 9 of 12 (final errors of the failures 0.69, 0.10, 0.69 m); the threshold allows one fewer."""
OUTSIDE = {  # measured final position errors in the comments (default sqp; IPOPT in brackets)
    # Closer in, where the robot stalls near the goal decides the outcome, and that depends on the
    # solver: track width -50% ends at 0.066 m with the default sqp but 0.0002 m with IPOPT (and with
    # sqp at tol_du 1e-4); these cases fail with every solver tried.
    "track width -60%": [f"{M}track_width_scale=0.4"],  # 0.40 m (0.40)
    "kv / 100: wheel time constant over 1 s": [f"{M}actuator_kv_scale=0.01"],  # 0.26 m
    "left radius +50%": [f"{M}wheel_radius_left_scale=1.5"],  # 0.11 m (0.077)
    "torque limit 0.02 N m": [f"{M}wheel_torque_limit=0.02"],  # 0.10 m
    "mass x5": [f"{M}chassis_mass_scale=5.0"],  # 0.22 m
    "computation delay of one sample": [f"{M}computation_delay=0.2"],  # 0.30 m (qrqp: 0.78 m)
}


def run(overrides):
    return run_experiment(load_config(FIG07, overrides)).metrics


@pytest.mark.parametrize("case", list(ENVELOPE))
def test_inside_the_envelope_the_nlmpc_passes(case):
    m = run(ENVELOPE[case])
    assert CRITERION.passed(m), (case, m["status"], m["failure_reason"], m["final_position_error"])


def test_random_corners_of_the_envelope_pass_at_the_stated_rate():
    """Each trial puts every key at one end of its range, drawn with a fixed seed."""
    rng = np.random.default_rng(2026)
    passed = []
    for trial in range(CORNER_TRIALS):
        overrides = [f"{k}={ends[rng.integers(2)]}" for k, ends in CORNERS.items()] + [f"seed={trial}"]
        passed.append(CRITERION.passed(run(overrides)))
    assert np.mean(passed) >= CORNER_SUCCESS, passed


@pytest.mark.parametrize("case", list(OUTSIDE))
def test_outside_the_envelope_it_fails(case):
    """A plant that ignored its mismatch would pass these too."""
    assert not CRITERION.passed(run(OUTSIDE[case])), case
