"""Samson's and Astolfi's laws: the paper's integrated errors and their analytic properties."""

import numpy as np
import pytest

from nlmpc_mj import run_experiment


def test_samson_integrated_error_is_the_papers(paper_run):
    r = paper_run("fig03_samson")
    assert r.metrics["integrated_error"] == pytest.approx(1.94, rel=0.05)


def test_samson_lyapunov_function_never_increases(paper_config):
    """V = (x^2 + y^2 + z^2) / 2 in the transformed coordinates has V' = -x^2 - z^2 <= 0."""
    r = run_experiment(paper_config("fig03_samson", "duration=4.0"))
    t, (x1, x2, th) = r.times, r.poses.T
    x = x1 * np.cos(th) + x2 * np.sin(th)
    y = -x1 * np.sin(th) + x2 * np.cos(th)
    z = th + y * np.sin(t)
    V = 0.5 * (x**2 + y**2 + z**2)
    assert np.all(np.diff(V) <= 1e-6)  # sampled at 1 ms with a zero-order hold: tiny excursions only
    assert V[-1] < 0.5 * V[0]


def test_astolfi_integrated_error_is_the_papers(paper_run):
    r = paper_run("fig04_astolfi")
    assert r.metrics["integrated_error"] == pytest.approx(0.28, rel=0.05)


def test_astolfi_x1_decays_at_rate_k(paper_config):
    """u = -k x1 / cos th makes x1' = u cos th = -k x1: x1(t) = x1(0) exp(-k t)."""
    r = run_experiment(paper_config("fig04_astolfi", "duration=3.0", "controller.k=1.5"))
    i = np.searchsorted(r.times, 2.0)
    # A 1 ms zero-order hold decays by (1 - k h) per step, not exp(-k h): 2.3e-3 relative after 2 s.
    assert r.poses[i, 0] == pytest.approx(2.0 * np.exp(-1.5 * r.times[i]), rel=4e-3)
    assert r.poses[i, 0] == pytest.approx(2.0 * (1 - 1.5e-3) ** i, rel=1e-3)


def test_astolfi_unsaturated_exceeds_the_robot_bounds_and_saturated_fails(paper_run, paper_config):
    free = paper_run("fig04_astolfi")
    assert free.metrics["max_abs_input"][0] > 2.0
    assert free.metrics["input_bound_violations"] > 0
    clipped = run_experiment(paper_config("fig04_astolfi", "controller.saturate=true"))
    assert clipped.metrics["input_bound_violations"] == 0
    assert clipped.metrics["final_position_error"] > 0.1
