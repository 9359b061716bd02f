"""The region-of-attraction study: its starts, its classes, and a start from which the paper's NLMPC never moves."""

import itertools
import math

import numpy as np
import pytest

from nlmpc_mj import load_config
from nlmpc_mj.studies.attraction import (
    CLASSES,
    Start,
    Thresholds,
    classify,
    counts,
    first_sample,
    grid_starts,
    path_length,
    run_start,
    start_config,
)

LATERAL = Start(0.0, 2.0, math.pi / 2)
"""2 m to the side of the goal, heading across it: fig. 7's NLMPC stalls here (docs/attraction.md)."""


def test_grid_starts_cover_the_square_without_the_goal():
    starts = grid_starts()
    assert len(starts) == 24 * 8
    assert len({(s.x, s.y, s.theta) for s in starts}) == len(starts)
    assert min(s.distance for s in starts) == pytest.approx(1.5)
    assert max(max(abs(s.x), abs(s.y)) for s in starts) == pytest.approx(3.0)
    headings = sorted({round(s.theta, 12) for s in starts})
    np.testing.assert_allclose(np.diff(headings), math.pi / 4)
    assert headings[0] == pytest.approx(-math.pi)


def test_path_length_of_a_hand_made_path():
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 4.0, 1.0], [3.0, 4.0, 2.0]])
    assert path_length(poses) == pytest.approx(7.0)


@pytest.mark.parametrize(
    ("status", "position", "heading", "path", "expected"),
    [
        ("completed", 0.049, 0.09, 3.0, "converged"),
        ("completed", 0.049, -0.09, 3.0, "converged"),
        ("completed", 0.051, 0.0, 3.0, "other"),
        ("completed", 0.0, 0.11, 3.0, "other"),
        ("completed", 0.0, 2 * math.pi - 0.05, 3.0, "converged"),  # a full turn more is the same heading
        ("completed", 2.0, 1.57, 0.009, "stalled"),
        ("failed", 0.0, 0.0, 3.0, "failed"),
    ],
)
def test_classify(status, position, heading, path, expected):
    assert classify(status, position, heading, path, Thresholds()) == expected


def test_counts_and_their_wilson_intervals():
    rows = [{"class": "converged"}] * 8 + [{"class": "stalled"}] * 2
    c = counts(rows)
    assert [c[k].n for k in CLASSES] == [8, 2, 0, 0]
    # Wilson's interval of 8 of 10 at 95%, by its formula.
    z, p, n = 1.959963984540054, 0.8, 10
    centre, half = (
        (p + z**2 / (2 * n)) / (1 + z**2 / n),
        z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n),
    )
    assert (c["converged"].low, c["converged"].high) == pytest.approx((centre - half, centre + half))
    assert c["failed"].low == 0.0


@pytest.fixture(scope="module")
def fig07():
    return load_config("paper/fig07_exponential")


def test_the_lateral_start_stalls_by_default_and_converges_with_accept_suboptimal(fig07):
    stalled = run_start(start_config(fig07, LATERAL, "kinematic", 6.0))
    assert stalled["class"] == "stalled" and stalled["path"] == 0.0
    assert stalled["final_position_error"] == pytest.approx(LATERAL.distance, abs=1e-9)
    assert stalled["solver_failures"] == 30  # every sample of 6 s at 0.2 s
    assert (stalled["first_u"], stalled["first_w"]) == (0.0, 0.0)
    fixed = run_start(start_config(fig07, LATERAL, "kinematic", 6.0, accept_suboptimal=True))
    assert fixed["class"] == "converged" and fixed["solver_failures"] == 0
    assert fixed["suboptimal"] >= 1  # the first sample's solve, taken at max_iter


def test_the_first_sample_of_the_lateral_start_ends_near_ipopts_optimum_but_not_stationary(fig07):
    f = first_sample(start_config(fig07, LATERAL, "kinematic", 6.0))
    assert f.status == "qrqp retry: Maximum_Iterations_Exceeded" and f.iterations == 2 * 200
    assert f.u_applied == (0.0, 0.0)  # the fallback before any successful plan
    assert f.violation <= 1e-6  # the point the solver returned is feasible
    assert f.guess_gradient > 100  # the warm start is nowhere near stationary
    costs = [c for _, c in f.cost_history]
    assert all(b <= a for a, b in itertools.pairwise(costs))  # daqp's SQP descends all along
    assert costs[-1] == pytest.approx(f.ipopt_cost, rel=1e-4)  # to IPOPT's optimum (an independent solver)
    assert f.history_gradient > 1e-6  # but not below sqpmethod's tol_du: the iteration limit


def test_ipopt_finds_the_terminal_constraint_out_of_reach_beyond_the_horizons_distance():
    """From (3, 3) the goal is 4.24 m away; in p dt = 2 s at |u| <= 2 m/s the robot covers at most 4 m."""
    from nlmpc_mj.studies.attraction import ipopt_first_status

    fig08 = load_config("paper/fig08_terminal_constraint")
    assert ipopt_first_status(start_config(fig08, Start(3.0, 3.0, 0.5), "kinematic", 1.0)) == (
        "Infeasible_Problem_Detected"
    )
    assert ipopt_first_status(start_config(fig08, Start(1.5, 0.0, 0.0), "kinematic", 1.0)) == "Solve_Succeeded"


def test_ring_starts_lie_on_their_circles_and_hold_the_lateral_start():
    from nlmpc_mj.studies.attraction import ring_starts

    starts = ring_starts()
    assert len(starts) == 2 * 8 * 8
    assert sorted({round(s.distance, 9) for s in starts}) == [1.0, 2.0]
    assert LATERAL in starts  # exactly on the axis
