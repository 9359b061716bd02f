"""Fixtures of the robustness tests: the small sweep, and one Dask cluster for the session."""

import pytest
from sweeps import SWEEP

from nlmpc_mj.robustness.spec import load_sweep


@pytest.fixture
def sweep(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SWEEP)
    return load_sweep(path)


@pytest.fixture(scope="session")
def dask_cluster():
    """A local Dask cluster of 2 single-threaded worker processes, on random ports (its HTTP server too), so that
    concurrent sessions coexist."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    with cluster:
        yield cluster
