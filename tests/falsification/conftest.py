"""Fixtures of the falsification tests: the still problem's sweep, and a pool of 2 local workers."""

import pytest
from falsify_problems import write_problem

from nlmpc_mj.robustness.runner import executor
from nlmpc_mj.robustness.spec import load_sweep


@pytest.fixture
def still(tmp_path):
    """The still problem, loaded."""
    return load_sweep(write_problem(tmp_path / "problem"))


@pytest.fixture(scope="module")
def pool():
    """Two local worker processes, shared by a module's tests."""
    with executor(2) as workers:
        yield workers
