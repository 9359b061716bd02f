"""Robustness in CI: the kinematic-model NLMPC on the MuJoCo robot meets the pass criterion across a stated
mismatch envelope, and fails outside it, as pass rates over replicates.

Pass criterion: the run completes (no tipping, no physics failure) with final position error <= 0.05 m
after fig. 7's 10 s. Each case runs REPLICATES times, each replicate with its own seed and initial pose
perturbed as a sweep's replicates are (N(0, [0.01 m, 0.01 m, 0.02 rad])). A verdict rests on a pass rate,
never on one trial: inside the envelope at least INSIDE_RATE of the replicates pass, outside at most
OUTSIDE_RATE. Every case was chosen where all measured replicates agreed (docs/robustness.md), so that
another CPU or library version moving one trial across a bifurcation cannot flip the verdict. The random
corners of the envelope are a Monte Carlo, and are checked the way a user's CI gate is: envelope_corners.toml's
[assert] table, decided sequentially at 95% confidence (nlmpc_mj.testing.assert_robust).

Two controllers: the paper's exponential-weight NLMPC (its bounds ask for about twice the acceleration the
robot has) and the feasible NLMPC (input-rate and lateral-acceleration bounds from the robot's limits).
"""

from pathlib import Path

import numpy as np
import pytest
from paths import MUJOCO

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.robustness.runner import read_results
from nlmpc_mj.robustness.spec import DEFAULT_INITIAL_STATE_STD, PassCriterion
from nlmpc_mj.testing import assert_robust

FIG07 = MUJOCO / "fig07_exponential.toml"
CRITERION = PassCriterion(0.05)
M = "plant.mismatch."
REPLICATES = 5
INSIDE_RATE = 0.8
"""Least pass rate inside the envelope: one replicate of five may fail."""
OUTSIDE_RATE = 0.2
"""Largest pass rate outside it: one replicate of five may pass."""
KV_HALF_SAMPLE = 0.125
"""kv scale at which the chassis speed's time constant is dt/2 = 0.1 s (nominal 14 ms; measured 0.11 s at 0.1)."""

CONTROLLERS = {
    "nlmpc_exponential": [],
    "nlmpc_feasible": ['controller.du_max="robot"', 'controller.lateral_accel_max="robot"'],
}
ENVELOPE = {
    "nominal": [],
    "left radius -10%": [f"{M}wheel_radius_left_scale=0.9"],
    "left radius +10%": [f"{M}wheel_radius_left_scale=1.1"],
    "right radius -10%": [f"{M}wheel_radius_right_scale=0.9"],
    "right radius +10%": [f"{M}wheel_radius_right_scale=1.1"],
    "track width -20%": [f"{M}track_width_scale=0.8"],
    "track width +20%": [f"{M}track_width_scale=1.2"],
    "kv: wheel time constant dt/2": [f"{M}actuator_kv_scale={KV_HALF_SAMPLE}"],
    "mass x2": [f"{M}chassis_mass_scale=2.0"],
    "sensor noise": [f"{M}sensor_noise_std=[0.005, 0.005, 0.01]"],
    "computation delay of half a sample": [f"{M}computation_delay=0.1"],
    "measurement delay of 50 ms": [f"{M}measurement_delay=0.05"],
    "computation delay measured (solve wall time)": [f'{M}computation_delay="measured"'],
}
OUTSIDE = {
    "track width -60%": [f"{M}track_width_scale=0.4"],
    "kv / 100: wheel time constant over 1 s": [f"{M}actuator_kv_scale=0.01"],
    "torque limit 0.015 N m": [f"{M}wheel_torque_limit=0.015"],
    "mass x8": [f"{M}chassis_mass_scale=8.0"],
    "computation delay of one sample": [f"{M}computation_delay=0.2"],
}
EXCLUDED = {
    ("nlmpc_exponential", "mass x2"): "9 of 10 replicates passed (replicate 1's final error 0.34 m)",
    ("nlmpc_exponential", "computation delay of half a sample"): "bifurcates: 4 of 10 replicates passed (measured)",
    ("nlmpc_exponential", "measurement delay of 50 ms"): "bifurcates: 4 of 10 replicates passed (measured)",
    ("nlmpc_feasible", "mass x8"): "slow rather than failed: 3 of 10 replicates passed (final errors 0.022-0.18 m)",
    ("nlmpc_feasible", "computation delay of one sample"): "7 of 10 replicates passed (final errors 0.017-0.17 m)",
}
"""(controller, case) pairs whose measured replicates disagreed: no verdict is asserted there, with the measured
outcome as the reason (10 replicates each at the default 1 ms step; the same replicates as the test's first five
and five more)."""
CORNERS = Path(__file__).with_name("envelope_corners.toml")
"""The random corners as a gate: every key at one end of its range per draw, from a perturbed initial pose; the
pass rates asserted at 95% confidence, sequentially (its [assert] table)."""


def replicate(r: int) -> list[str]:
    """Replicate r's seed and perturbed initial pose (fig. 7 starts at [-0.5, 0.5, 1.0])."""
    rng = np.random.default_rng(np.random.SeedSequence(2026, spawn_key=(r,)))
    pose = np.array([-0.5, 0.5, 1.0]) + rng.normal(0.0, 1.0, 3) * np.array(DEFAULT_INITIAL_STATE_STD)
    return [f"initial_state=[{', '.join(repr(float(v)) for v in pose)}]", f"seed={r}"]


def run(overrides: list[str]) -> dict:
    return run_experiment(load_config(FIG07, overrides)).metrics


def pass_rate(controller: str, case: list[str]) -> tuple[float, list[float]]:
    """The pass rate over REPLICATES replicates, and each replicate's final position error [m]."""
    metrics = [run([*CONTROLLERS[controller], *case, *replicate(r)]) for r in range(REPLICATES)]
    return float(np.mean([CRITERION.passed(m) for m in metrics])), [m["final_position_error"] for m in metrics]


def _cases(table: dict[str, list[str]]) -> list:
    return [
        pytest.param(c, k, marks=pytest.mark.skip(reason=EXCLUDED[(c, k)])) if (c, k) in EXCLUDED else (c, k)
        for c in CONTROLLERS
        for k in table
    ]


@pytest.mark.parametrize(("controller", "case"), _cases(ENVELOPE))
def test_inside_the_envelope_the_nlmpc_passes(controller, case):
    rate, errors = pass_rate(controller, ENVELOPE[case])
    assert rate >= INSIDE_RATE, (controller, case, errors)


def test_random_corners_of_the_envelope_pass_at_the_asserted_rates(tmp_path):
    """The gate's own assertions (what a user's CI runs): a controller whose rate fell below its bound fails here
    with the sweep's line; one the budget could not decide fails too."""
    verdicts = assert_robust(CORNERS, out=tmp_path, workers=2)
    assert {v.assertion.controller: v.outcome for v in verdicts} == dict.fromkeys(CONTROLLERS, "holds")
    rows = read_results(tmp_path / "results.csv")
    for v in verdicts:  # the decision rests on the trials kept, in index order: the kept rows' own rate
        mine = [r for r in rows if r["controller"] == v.assertion.controller]
        assert len(mine) == v.trials and v.rate == pytest.approx(np.mean([r["passed"] is True for r in mine]))


@pytest.mark.parametrize(("controller", "case"), _cases(OUTSIDE))
def test_outside_the_envelope_it_fails(controller, case):
    """A plant that ignored its mismatch would pass these too."""
    rate, errors = pass_rate(controller, OUTSIDE[case])
    assert rate <= OUTSIDE_RATE, (controller, case, errors)
