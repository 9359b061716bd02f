"""Provenance: the versions of nlmpc-mj and its numerical libraries, the git commit of the checkout, Python and
the platform, as metrics.json, summary.md and the recording state them; computed once per process."""

import importlib.metadata
import platform
import shutil
import subprocess
import time

import casadi
import mujoco
import numpy as np
import pytest
import rerun

from nlmpc_mj import provenance as prov

GIT = shutil.which("git")


def git(*args: str, cwd) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()


def test_versions_are_the_installed_ones():
    p = prov.provenance()
    assert set(p) == {*prov.DISTRIBUTIONS, "git_commit", "git_dirty", "python", "platform"}
    assert set(prov.DISTRIBUTIONS) == {"nlmpc_mj", "mujoco", "casadi", "numpy", "rerun_sdk"}
    for key, dist in prov.DISTRIBUTIONS.items():
        assert p[key] == importlib.metadata.version(dist), key
    assert (p["mujoco"], p["casadi"], p["numpy"], p["rerun_sdk"]) == (
        mujoco.__version__,
        casadi.__version__,
        np.__version__,
        rerun.__version__,
    )
    assert p["python"] == platform.python_version() and p["platform"] == platform.platform()


@pytest.mark.skipif(GIT is None, reason="no git binary")
def test_the_commit_is_the_checkouts_head():
    root = prov.PACKAGE_DIR.parent
    if subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=root, capture_output=True).returncode != 0:
        pytest.skip("the package does not run from a git checkout here")
    assert prov.provenance()["git_commit"] == git("rev-parse", "HEAD", cwd=root)
    assert isinstance(prov.provenance()["git_dirty"], bool)
    commit, dirty = prov._git(prov.PACKAGE_DIR)  # afresh: the cached flag may predate an edit
    assert commit == git("rev-parse", "HEAD", cwd=root)
    assert dirty == bool(git("status", "--porcelain", "--untracked-files=no", cwd=root))


@pytest.mark.skipif(GIT is None, reason="no git binary")
def test_commit_and_dirty_flag_of_a_checkout_and_none_outside_one(tmp_path):
    """A checkout whose top level holds the package: its HEAD, and dirty once a tracked file changes. The
    package installed in a folder of some other repository (a venv inside a checkout), or in no repository:
    no commit."""
    repo = tmp_path / "checkout"
    (repo / "nlmpc_mj").mkdir(parents=True)
    (repo / "nlmpc_mj" / "__init__.py").write_text("")
    git("init", "-q", cwd=repo)
    git("add", ".", cwd=repo)
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "x", cwd=repo)
    assert prov._git(repo / "nlmpc_mj") == (git("rev-parse", "HEAD", cwd=repo), False)
    (repo / "untracked.txt").write_text("x")
    assert prov._git(repo / "nlmpc_mj")[1] is False  # untracked files do not count
    (repo / "nlmpc_mj" / "__init__.py").write_text("x = 1\n")
    assert prov._git(repo / "nlmpc_mj")[1] is True
    wheel = repo / "venv" / "site-packages" / "nlmpc_mj"
    wheel.mkdir(parents=True)
    assert prov._git(wheel) == (None, None)
    alone = tmp_path / "site-packages" / "nlmpc_mj"
    alone.mkdir(parents=True)
    assert prov._git(alone) == (None, None)


def test_no_git_binary_gives_no_commit(monkeypatch):
    monkeypatch.setattr(prov.shutil, "which", lambda name: None)
    assert prov._git(prov.PACKAGE_DIR) == (None, None)


def test_computed_once_per_process_and_a_fresh_copy_each_call():
    first = prov.provenance()
    first["numpy"] = "changed"
    assert prov.provenance()["numpy"] == np.__version__
    start = time.perf_counter()
    for _ in range(1000):
        prov.provenance()
    assert (time.perf_counter() - start) / 1000 < 1e-4  # no git call after the first: about 1 us


def test_version_line_for_the_cli():
    line = prov.version()
    p = prov.provenance()
    assert line.startswith(f"nlmpc-mj {importlib.metadata.version('nlmpc-mj')} (")
    for dist in ("mujoco", "casadi", "numpy", "rerun-sdk"):
        assert f"{dist} {importlib.metadata.version(dist)}" in line
    assert f"Python {platform.python_version()}" in line
    if p["git_commit"]:
        assert f"git {str(p['git_commit'])[:7]}" in line


def test_refresh_recomputes_and_summaries_use_it(monkeypatch):
    """The cached entry stays until refreshed; summary.md's line is always as the checkout is now."""
    before = prov.provenance()
    monkeypatch.setattr(prov, "_git", lambda package_dir: ("f" * 40, False))
    assert prov.provenance() == before  # cached
    assert "git commit `" + "f" * 40 + "`" in prov.summary_line()
    assert prov.provenance()["git_commit"] == "f" * 40  # the refreshed entry is now the cached one
    monkeypatch.undo()
    again = prov.provenance(refresh=True)
    assert again["git_commit"] != "f" * 40 and {k: again[k] for k in prov.DISTRIBUTIONS} == {
        k: before[k] for k in prov.DISTRIBUTIONS
    }


def test_the_lock_pins_every_recorded_library_and_is_read_as_pip_would(tmp_path, monkeypatch):
    pins = prov.locked_versions()
    assert {"mujoco", "casadi", "numpy", "rerun-sdk"} <= set(pins)  # rerun_sdk / Rerun-SDK normalised
    lock = tmp_path / "constraints.txt"
    lock.write_text("# a comment\nMuJoCo==9.9.9  # trailing\nrerun_sdk==0.1.0\nnumpy>=2\n\n")
    monkeypatch.setattr(prov, "lock_file", lambda: lock)
    prov.locked_versions.cache_clear()
    try:
        assert prov.locked_versions() == {"mujoco": "9.9.9", "rerun-sdk": "0.1.0"}  # a range is no pin
        p = {"nlmpc_mj": "0.1.0", "mujoco": "9.9.9", "casadi": "3.8.2", "numpy": "2.4.6", "rerun_sdk": "0.2.0"}
        assert prov.off_lock(p) == {"rerun-sdk": ("0.2.0", "0.1.0")}
        line = prov.lock_line(p)
        assert line.startswith("**Not the lock's versions**") and "rerun-sdk 0.2.0 (lock: 0.1.0)" in line
        assert "mujoco" not in line
        assert prov.lock_line({**p, "rerun_sdk": "0.1.0"}) == "The libraries are the lock's versions (constraints.txt)."
    finally:
        prov.locked_versions.cache_clear()


def test_the_lock_is_the_checkouts_constraints_file():
    path = prov.lock_file()
    assert path is not None and path.name == "constraints.txt"
    lines = [line for line in path.read_text().splitlines() if line and not line.startswith("#")]
    assert all("==" in line for line in lines), "the lock pins every package it lists"
