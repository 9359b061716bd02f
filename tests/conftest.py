"""Shared fixtures: configs built from the shipped paper experiments, runs shared by the session, the
compile cache, and controllers built afresh for each test."""

from __future__ import annotations

import numpy as np
import pytest
from paths import PAPER

from nlmpc_mj import load_config, run_experiment

IPOPT = 'controller.solver="ipopt"'
"""The override that makes a paper experiment the IPOPT baseline run."""


@pytest.fixture
def paper_config():
    """Load a paper experiment by stem, with optional --set overrides."""

    def load(stem: str, *overrides: str):
        return load_config(PAPER / f"{stem}.toml", list(overrides))

    return load


def _read_only(result):
    """The result with its arrays made read-only: a test that writes into a shared run fails at once."""
    for array in (result.times, result.poses, result.refs, *result.control.pose, *result.control.command):
        if isinstance(array, np.ndarray):
            array.flags.writeable = False
    return result


@pytest.fixture(scope="session")
def paper_run():
    """A paper experiment's run by stem and overrides, run once per session and shared by every test that
    asks for it (tests only read it). For baseline runs and default runs that several tests compare with;
    a test about how a run is built (caches, fallbacks, determinism) runs its own."""
    runs: dict[tuple[str, tuple[str, ...]], object] = {}

    def run(stem: str, *overrides: str):
        key = (stem, overrides)
        if key not in runs:
            runs[key] = _read_only(run_experiment(load_config(PAPER / f"{stem}.toml", list(overrides))))
        return runs[key]

    return run


@pytest.fixture(scope="session")
def ipopt_baseline(paper_run):
    """The IPOPT baseline run of a paper experiment (exact Hessian), once per session."""
    return lambda stem: paper_run(stem, IPOPT)


@pytest.fixture(autouse=True, scope="session")
def compile_cache(tmp_path_factory):
    """Compiled Hessians go to a fresh cache per test session, unless NLMPC_MJ_CACHE names one (a cache
    shared by concurrent sessions is safe: a library is built under a lock and checked by its hash)."""
    import os

    if os.environ.get("NLMPC_MJ_CACHE"):
        yield
        return
    os.environ["NLMPC_MJ_CACHE"] = str(tmp_path_factory.mktemp("compiled"))
    yield
    del os.environ["NLMPC_MJ_CACHE"]


@pytest.fixture(autouse=True)
def fresh_prepared_problems():
    """Each test builds its controllers afresh: the per-process reuse must not hide a fallback."""
    from nlmpc_mj.controllers.nlmpc import clear_prepared

    clear_prepared()
    yield
