"""Metrics against analytic cases."""

import numpy as np
import pytest

from nlmpc_mj.metrics import integrated_error, integrated_position_error, settling_time


def test_integrated_error_of_an_exponential_decay():
    """|e|^2 = e^{-2t} over [0, T]: (1/T) (1 - e^{-2T}) / 2."""
    t = np.linspace(0.0, 4.0, 40001)
    poses = np.stack([np.exp(-t), np.zeros_like(t), np.zeros_like(t)], -1)
    got = integrated_error(t, poses, np.zeros_like(poses))
    assert got == pytest.approx((1 - np.exp(-8.0)) / 2 / 4.0, rel=1e-7)


def test_settling_time_is_the_last_entry_into_the_band():
    t = np.linspace(0.0, 10.0, 1001)
    pos = np.where(t < 3.0, 0.5, 0.005)
    pos[500] = 0.02  # a late excursion at t = 5 s
    poses = np.stack([pos, np.zeros_like(t), np.zeros_like(t)], -1)
    assert settling_time(t, poses, np.zeros_like(poses)) == pytest.approx(5.01)
    poses[:, 2] = 0.03  # heading never inside 0.02 rad
    assert settling_time(t, poses, np.zeros_like(poses)) is None


def test_integrated_position_error_ignores_an_extra_turn_of_the_heading():
    """On the reference path but one full turn behind in the continuous heading: the paper's measure counts
    (2 pi)^2, the position-only one nothing."""
    t = np.linspace(0.0, 2.0, 201)
    refs = np.stack([np.cos(t), np.sin(t), t], -1)
    poses = refs + np.array([0.0, 0.0, 2 * np.pi])
    assert integrated_error(t, poses, refs) == pytest.approx((2 * np.pi) ** 2)
    assert integrated_position_error(t, poses, refs) == 0.0
    poses[:, 0] += 0.1
    assert integrated_position_error(t, poses, refs) == pytest.approx(0.01)


def test_the_warnings_line_is_one_line_with_the_commonest_kinds():
    from nlmpc_mj.metrics import warnings_line

    assert warnings_line({"solver": {}, "physics": {}}) is None
    line = warnings_line(
        {"solver": {"Infeasible_Problem_Detected": 2}, "physics": {"Linesearch objective is not convex": 50, "a": 1}}
    )
    assert line == (
        "warning: 2 solver warnings (Infeasible_Problem_Detected: 2), 51 MuJoCo warnings (Linesearch objective is "
        "not convex: 50, a: 1); counts in metrics.json (warnings)"
    )
    many = warnings_line({"solver": {f"s{i}": 10 - i for i in range(8)}, "physics": {}}, shown=2)
    assert many == "warning: 52 solver warnings (s0: 10, s1: 9, and 6 more kinds); counts in metrics.json (warnings)"


def test_solves_accepted_at_max_iter_are_counted_apart_from_failures():
    """With accept_suboptimal, every solve of fig. 7 limited to 3 iterations stops at the limit and is used: the
    run has no solver failure, and its warnings count each solve as accepted."""
    from nlmpc_mj import load_config, run_experiment

    for accept in (False, True):
        cfg = load_config(
            "paper/fig07_exponential",
            ["duration=1.0", "controller.max_iter=3", f"controller.accept_suboptimal={str(accept).lower()}"],
        )
        m = run_experiment(cfg).metrics
        counted = sum(m["warnings"]["solver"].values())
        accepted = {k: v for k, v in m["warnings"]["solver"].items() if k.startswith("accepted: ")}
        assert counted == m["steps"] == 5  # every solve stops at 3 iterations, used or not
        assert m["solver_failures"] == (0 if accept else 5)
        assert sum(accepted.values()) == (5 if accept else 0)
