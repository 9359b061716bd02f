"""The nearest failure: on the still problem, whose nearest failure is analytic, and on one key, where it must
agree with ``nlmpc-mj margin``'s bisection of the same key."""

import numpy as np
import pytest
from falsify_problems import BOUND, NOMINAL, SWEEP, nearest_distance, start, write_problem

from nlmpc_mj.falsification import evaluate, search_space
from nlmpc_mj.falsification.nearest import BATCH, RESOLUTION, nearest_failure
from nlmpc_mj.robustness.margin import run_margins
from nlmpc_mj.robustness.spec import load_sweep

DELAY = """
name = "delay"
base = "paper/fig07_exponential"
seed = 3
set = { duration = 2.0 }
[controllers]
exp = {}
[margin]
"plant.mismatch.measurement_delay" = { nominal = 0.0, low = 0.0, high = 0.3, resolution = 0.01 }
[search]
"plant.mismatch.measurement_delay" = { low = 0.0, high = 0.3 }
"""
"""Fig. 7 on the kinematic plant for 2 s, its measurement delay searched: it fails from about 0.09 s."""


def edge_distance() -> float:
    """The nearest failure of the corner at (-1, -1) (the failing set is four corners, apart): on the edge x = -1,
    at y = -sqrt(BOUND^2 - 1), theta nominal; its distance from nominal in range units (2 m)."""
    return float(np.hypot(-1.0 - NOMINAL[0], -np.sqrt(BOUND**2 - 1.0) - NOMINAL[1])) / 2.0


@pytest.mark.parametrize(
    ("corner", "expected"), [((0.02, 0.98, 0.9), nearest_distance), ((0.05, 0.03, 0.1), edge_distance)]
)
def test_the_nearest_failure_of_a_corner_is_its_analytic_nearest_point(still, pool, corner, expected):
    """From a counterexample in the corner nominal lies towards, the nearest failure is on the ray from the goal
    through nominal, (BOUND - |nominal|) / 2 range units away; from the opposite corner (another failing region:
    the search is local) on that corner's edge. Within twice the resolution, and never nearer (it fails)."""
    space = search_space(still)
    (example,) = evaluate(still, "still", [space.values(corner)], pool)
    assert example.falsifies
    near = nearest_failure(still, "still", space, corner, example, pool, budget=100, seed=0)
    assert near.evaluation.falsifies and near.simulations <= 100
    x, y, _ = start(near.point)
    assert np.hypot(x, y) > BOUND  # it fails: analytic
    assert expected() <= near.distance <= expected() + 2 * RESOLUTION
    assert near.distance == pytest.approx(np.linalg.norm(list(near.offsets.values())))
    if expected is nearest_distance:  # on the ray from the goal through nominal (-0.5, 0.5): x = -y
        assert x == pytest.approx(-y, abs=0.05)


def test_one_key_agrees_with_the_margin_bisection_within_its_resolution(tmp_path, pool):
    path = tmp_path / "delay.toml"
    path.write_text(DELAY)
    sweep = load_sweep(path)
    (margin,) = run_margins(sweep, pool)
    assert not margin.beyond_range and not margin.fails_at_nominal
    space = search_space(sweep)
    (example,) = evaluate(sweep, "exp", [space.values([1.0])], pool)
    near = nearest_failure(sweep, "exp", space, [1.0], example, pool)
    found = space.values(near.point)["plant.mismatch.measurement_delay"]
    assert near.evaluation.falsifies and margin.good.value < found
    assert abs(found - margin.bad.value) <= 0.01
    assert near.distance == pytest.approx(found / 0.3)


def test_a_failing_nominal_is_its_own_nearest_failure(tmp_path, pool):
    """A box whose nominal start is outside the circle: distance 0, found in the first round (the segment's start
    and its first points)."""
    text = SWEEP.replace("initial_input = [0.0, 0.0]", "initial_input = [0.0, 0.0], initial_state = [-0.9, 0.9, 0.0]")
    sweep = load_sweep(write_problem(tmp_path, text))
    space = search_space(sweep)
    (example,) = evaluate(sweep, "still", [space.values([1.0, 1.0, 1.0])], pool)
    near = nearest_failure(sweep, "still", space, [1.0, 1.0, 1.0], example, pool)
    assert near.distance == 0.0 and near.simulations == BATCH + 1 and near.bracket is None
