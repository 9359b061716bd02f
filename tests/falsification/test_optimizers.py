"""The optimisers behind ask/tell: the box, seeds, fixed generations, and convergence on a known minimum."""

import numpy as np
import pytest

from nlmpc_mj.errors import ConfigError
from nlmpc_mj.falsification.optimizers import OPTIMIZERS, RANDOM_GENERATION, TPE_GENERATION, make_optimizer

MINIMUM = np.array([0.3, 0.8])
"""The known minimiser of the test function in the unit square."""


def sphere(points: np.ndarray) -> list[float]:
    """Squared distance to MINIMUM: its minimum is 0, at MINIMUM."""
    return [float(np.sum((p - MINIMUM) ** 2)) for p in points]


def minimise(name: str, seed: int, evaluations: int) -> tuple[np.ndarray, list[float]]:
    """Every point asked until ``evaluations`` are told, and their values."""
    opt = make_optimizer(name, 2, seed)
    asked, values = [], []
    while len(values) < evaluations:
        points = opt.ask()
        told = sphere(points)
        opt.tell(points, told)
        asked += list(points)
        values += told
    return np.array(asked), values


@pytest.mark.parametrize("name", list(OPTIMIZERS))
def test_points_lie_in_the_unit_box_and_a_seed_gives_the_same_points(name):
    first, _ = minimise(name, 7, 40)
    again, _ = minimise(name, 7, 40)
    other, _ = minimise(name, 8, 40)
    assert first.shape[1] == 2 and np.all((first >= 0) & (first <= 1))
    assert np.array_equal(first, again) and not np.array_equal(first, other)


def test_random_search_is_numpys_generator_in_generations():
    opt = make_optimizer("random", 3, 11)
    points = np.concatenate([opt.ask() for _ in range(3)])
    assert points.shape == (3 * RANDOM_GENERATION, 3)
    assert np.array_equal(points, np.random.default_rng(11).uniform(0, 1, (3 * RANDOM_GENERATION, 3)))


def test_cmaes_converges_to_the_known_minimum():
    """CMA-ES from a random mean with step 0.3: within 300 evaluations to 1e-3 of the minimiser."""
    points, values = minimise("cmaes", 0, 300)
    best = points[int(np.argmin(values))]
    assert np.linalg.norm(best - MINIMUM) < 1e-3


@pytest.mark.parametrize("name", ["random", "cmaes", "tpe"])
def test_one_key_at_a_face_of_the_box_is_found(name):
    """One dimension, f = x: its minimum at the face x = 0 (the usual case of one monotone key); every
    optimiser's points are (n, 1) in the box, and after 100 evaluations the best is within 0.01 of the face."""
    opt = make_optimizer(name, 1, 0)
    seen = []
    while len(seen) < 100:
        points = opt.ask()
        assert points.shape[1] == 1 and np.all((points >= 0) & (points <= 1))
        opt.tell(points, [float(p[0]) for p in points])
        seen.extend(float(p[0]) for p in points)
    assert min(seen) < 0.01


def test_cmaes_population_is_4_plus_3_ln_d():
    assert len(make_optimizer("cmaes", 3, 0).ask()) == 4 + int(3 * np.log(3))


def test_tpe_uses_its_model_after_the_random_start():
    """TPE in generations of 4: after 80 evaluations its best is within 0.05 of the minimiser, closer than
    the uniform search's best with the same seed and budget."""
    points, values = minimise("tpe", 0, 80)
    assert len(points) == 80 and len(points) % TPE_GENERATION == 0
    best = np.linalg.norm(points[int(np.argmin(values))] - MINIMUM)
    uniform, u_values = minimise("random", 0, 80)
    assert best < 0.05 and best < np.linalg.norm(uniform[int(np.argmin(u_values))] - MINIMUM)


def test_two_cmaes_searches_in_one_process_do_not_share_a_stream():
    """Interleaved, each gives the points it gives alone (no numpy global state)."""
    alone = make_optimizer("cmaes", 2, 3).ask()
    a, b = make_optimizer("cmaes", 2, 3), make_optimizer("cmaes", 2, 4)
    b.ask()
    np.random.seed(0)  # numpy's global stream, moved on: not theirs
    assert np.array_equal(a.ask(), alone)


def test_an_unknown_optimiser_names_the_valid_ones():
    with pytest.raises(ConfigError, match="unknown optimiser 'bo'; valid: random, cmaes, tpe"):
        make_optimizer("bo", 2, 0)
