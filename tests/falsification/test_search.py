"""The search loop on the still problem (analytic robustness): the count to the first counterexample, the
counterexample's robustness, failed evaluations, and the budget."""

import math

import numpy as np
import pytest
from falsify_problems import BOUND, SWEEP, robustness, start, write_problem

from nlmpc_mj.errors import ConfigError
from nlmpc_mj.falsification import falsify
from nlmpc_mj.falsification.evaluate import Evaluation
from nlmpc_mj.falsification.optimizers import RANDOM_GENERATION
from nlmpc_mj.falsification.search import penalised
from nlmpc_mj.robustness.runner import executor
from nlmpc_mj.robustness.spec import load_sweep, requirement_names


def replay(seed: int, budget: int) -> np.ndarray:
    """The random optimiser's draws, replayed independently: numpy's Generator, 3 uniforms per point."""
    generations = -(-budget // RANDOM_GENERATION)
    return np.random.default_rng(seed).uniform(0.0, 1.0, (generations * RANDOM_GENERATION, 3))[:budget]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_search_stops_at_the_first_draw_outside_the_circle(still, pool, seed):
    draws = replay(seed, 100)
    first = next(i for i, u in enumerate(draws) if robustness(u) < 0)
    result = falsify(still, "still", "random", 100, seed, pool)
    assert result.falsified and result.simulations == first + 1
    example = result.counterexample
    assert example.robustness == pytest.approx(robustness(draws[first]), abs=1e-12)
    analytic = [robustness(u) for u in draws[: first + 1]]
    assert [e.robustness for e in result.history] == pytest.approx(analytic, abs=1e-12)
    assert result.best is example and result.lowest[-1] == example.robustness


def test_a_search_without_a_counterexample_runs_its_budget(still, pool):
    """A box inside the circle: every start passes; the count is the budget (not a multiple of a generation)."""
    from nlmpc_mj.falsification.space import search_space

    space = search_space(still)
    inner = [d.__class__(d.name, d.key, d.index, -0.5, 0.5, d.nominal) if d.index < 2 else d for d in space.dimensions]
    box = space.__class__(tuple(inner), space.origin)
    result = falsify(still, "still", "cmaes", 13, 0, pool, box)
    assert not result.falsified and result.simulations == 13 == len(result.history)
    assert min(e.robustness for e in result.history) >= BOUND - math.hypot(0.5, 0.5) - 1e-12


def test_a_raising_run_is_a_failed_evaluation_never_a_counterexample(still, pool):
    """The controller raises exactly where the start would fail: no counterexample, and every draw outside
    the circle is a failed evaluation with its reason."""
    budget = 24
    draws = replay(4, budget)
    outside = [i for i, u in enumerate(draws) if robustness(u) < 0]
    assert outside, "the replay must reach outside the circle for the test to mean anything"
    result = falsify(still, "raises", "random", budget, 4, pool)
    assert not result.falsified and result.simulations == budget
    assert [i for i, _ in result.failed_evaluations] == outside
    assert all(e.status == "error" and "outside the circle" in e.reason for _, e in result.failed_evaluations)


def test_a_run_that_kills_its_worker_is_a_crashed_evaluation_never_a_counterexample(still, pool):
    """The worker dies exactly where the start would fail: rerun alone, it dies again; the search goes on."""
    budget = 24
    outside = [i for i, u in enumerate(replay(4, budget)) if robustness(u) < 0]
    result = falsify(still, "dies", "random", budget, 4, pool)
    assert not result.falsified and result.simulations == budget
    assert [i for i, _ in result.failed_evaluations] == outside
    assert all(e.status == "crashed" and "status 3" in e.reason for _, e in result.failed_evaluations)


def test_a_failed_evaluation_is_told_the_highest_robustness_seen():
    ok = [Evaluation({}, "completed", r, requirements={"pass": r}) for r in (0.2, 0.7)]
    lost = Evaluation({}, "error", None, reason="boom")
    assert penalised([ok[0], lost], ok) == [0.2, 0.7]
    assert penalised([lost], []) == [1.0]


def test_a_budget_below_one_or_an_unknown_controller_is_a_config_error(still, pool):
    with pytest.raises(ConfigError, match="budget"):
        falsify(still, "still", "random", 0, 0, pool)
    with pytest.raises(ConfigError, match="valid: still, raises, dies"):
        falsify(still, "nope", "random", 5, 0, pool)


def test_an_stl_requirement_is_the_objective(tmp_path, pool):
    """A formula instead of the pass rule: the still robot's position error is its initial distance throughout,
    so ``always[0,0.4](position_error < 1.0)`` has robustness 1 - sqrt(x0^2 + y0^2) [m]; the random search stops
    at the first draw outside the unit circle."""
    text = SWEEP.replace(f"[pass]\nfinal_position_error = {BOUND}\n", "").replace(
        "[search]", '[requirements]\nnear = "always[0,0.4](position_error < 1.0)"\n[search]'
    )
    sweep = load_sweep(write_problem(tmp_path, text))
    assert requirement_names(sweep) == ["near"]
    draws = replay(2, 60)
    distance = [float(np.hypot(*start(u)[:2])) for u in draws]
    first = next(i for i, d in enumerate(distance) if d > 1.0)
    result = falsify(sweep, "still", "random", 60, 2, pool)
    assert result.simulations == first + 1 and list(result.counterexample.requirements) == ["near"]
    assert [e.robustness for e in result.history] == pytest.approx([1.0 - d for d in distance[: first + 1]], abs=1e-9)


def test_a_montecarlo_table_is_searched_as_its_box(tmp_path, pool):
    """The same box given as [montecarlo.keys] uniforms (a sweep file as it is): the same search, point for point."""
    text = SWEEP.split("[search]")[0] + (
        "[montecarlo]\ntrials = 1\n[montecarlo.keys]\n"
        '"initial_state" = { dist = "uniform", low = [-1.0, -1.0, -3.0], high = [1.0, 1.0, 3.0] }\n'
    )
    montecarlo = load_sweep(write_problem(tmp_path / "mc", text))
    searched = load_sweep(write_problem(tmp_path / "search"))
    a, b = (falsify(s, "still", "random", 40, 3, pool) for s in (montecarlo, searched))
    assert a.simulations == b.simulations and a.points == b.points
    assert [e.robustness for e in a.history] == [e.robustness for e in b.history]


def test_a_search_on_a_dask_cluster_is_the_search_on_local_workers(still, pool):
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    with cluster, executor(1, cluster.scheduler_address) as dask:
        on_dask = falsify(still, "still", "cmaes", 40, 1, dask)
    local = falsify(still, "still", "cmaes", 40, 1, pool)
    assert on_dask.falsified and on_dask.points == local.points
    assert [e.robustness for e in on_dask.history] == [e.robustness for e in local.history]
