"""Shared fixtures: configs built from the shipped paper experiments."""

from __future__ import annotations

import pytest
from paths import PAPER

from nlmpc_mj import load_config


@pytest.fixture
def paper_config():
    """Load a paper experiment by stem, with optional --set overrides."""

    def load(stem: str, *overrides: str):
        return load_config(PAPER / f"{stem}.toml", list(overrides))

    return load


@pytest.fixture(autouse=True, scope="session")
def compile_cache(tmp_path_factory):
    """Compiled Hessians go to a fresh cache per test session, unless NLMPC_MJ_CACHE names one."""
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
