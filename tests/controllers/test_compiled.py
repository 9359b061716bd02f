"""Compiling CasADi Functions to C: same numbers as interpreted, cached between runs, clean fallbacks."""

import hashlib

import casadi as ca
import numpy as np
import pytest

from nlmpc_mj.controllers import compiled


@pytest.fixture
def function():
    x = ca.SX.sym("x", 3)
    return ca.Function("probe", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[2] ** 3 / (1 + x[0] ** 2))])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("NLMPC_MJ_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_compiled_function_matches_the_interpreted_one_and_is_cached(function, cache):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    first = compiled.compile_function(function)
    assert first.compiled and not first.cache_hit and first.reason is None
    x = np.array([0.3, -1.2, 2.0])
    expected = [np.sin(0.3) * -1.2, 8.0 / 1.09]
    np.testing.assert_allclose(first.function(x).full().ravel(), expected, rtol=1e-14)
    assert len(list(cache.glob("probe_*.so"))) == 1
    second = compiled.compile_function(function)
    assert second.compiled and second.cache_hit
    np.testing.assert_allclose(second.function(x).full().ravel(), expected, rtol=1e-14)
    assert not list(cache.glob(".build-*")), "no temporary files left behind"


def test_a_changed_function_gets_its_own_library(function, cache):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    compiled.compile_function(function)
    y = ca.SX.sym("x", 3)
    other = compiled.compile_function(ca.Function("probe", [y], [ca.vertcat(y[0], y[1])]))
    assert not other.cache_hit
    assert len(list(cache.glob("probe_*.so"))) == 2


def test_without_a_compiler_the_function_runs_interpreted(function, cache, monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.delenv("CC", raising=False)
    result = compiled.compile_function(function)
    assert not result.compiled and result.function is function
    assert result.reason == "no C compiler on PATH" and compiled.fallbacks[-1] == result.reason


def test_a_failing_compiler_is_reported_once_and_the_function_runs_interpreted(function, cache, monkeypatch, capsys):
    monkeypatch.setenv("CC", "false")  # exists on PATH, exits 1
    monkeypatch.setattr(compiled, "_warned", set())
    for _ in range(2):
        result = compiled.compile_function(function)
        assert not result.compiled and result.function is function
        assert result.reason.startswith("false failed (1)")
    err = capsys.readouterr().err
    assert err.count("warning: running probe interpreted: false failed (1)") == 1
    assert not list(cache.glob("*.so"))


def test_a_cc_that_is_not_on_path_is_named(function, cache, monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc -O3")
    result = compiled.compile_function(function)
    assert not result.compiled and result.reason == "$CC (no-such-cc -O3) not found on PATH"


def test_an_unwritable_cache_falls_back(function, tmp_path, monkeypatch):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("NLMPC_MJ_CACHE", str(blocker / "cache"))
    result = compiled.compile_function(function)
    assert not result.compiled
    assert result.reason.startswith("cannot write the compile cache")


@pytest.mark.parametrize("damage", ["garbage", "truncated", "garbage with a matching digest"])
def test_a_damaged_cached_library_is_rebuilt(function, cache, damage):
    """A truncated library would crash the process when loaded (SIGBUS); the digest catches it first."""
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    compiled.compile_function(function)
    (library,) = cache.glob("probe_*.so")
    good = library.read_bytes()
    bad = good[:4000] if damage == "truncated" else b"not a shared library"
    library.unlink()  # a new inode: this process may still map the old one
    library.write_bytes(bad)
    if damage == "garbage with a matching digest":
        library.with_suffix(".sha256").write_text(hashlib.sha256(bad).hexdigest())
    result = compiled.compile_function(function)
    assert result.compiled and not result.cache_hit
    np.testing.assert_allclose(result.function([0.3, -1.2, 2.0]).full().ravel(), [np.sin(0.3) * -1.2, 8.0 / 1.09])
    assert library.read_bytes() != bad


def test_cflags_and_the_machine_are_part_of_the_key(function, cache, monkeypatch):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    compiled.compile_function(function)
    monkeypatch.setenv("CFLAGS", "-O1")
    assert not compiled.compile_function(function).cache_hit
    assert len(list(cache.glob("probe_*.so"))) == 2


def test_a_function_compiled_with_its_jacobian_differentiates_like_the_interpreted_one(function, cache):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    result = compiled.compile_function(function, with_jacobian=True)
    assert result.compiled
    x = ca.MX.sym("x", 3)
    jac = ca.Function("J", [x], [ca.jacobian(result.function(x), x)])
    point = np.array([0.3, -1.2, 2.0])
    # d/dx of [sin(x0) x1, x2^3 / (1 + x0^2)], by hand
    expected = [
        [np.cos(0.3) * -1.2, np.sin(0.3), 0.0],
        [-(8.0 * 2 * 0.3) / 1.09**2, 0.0, 3 * 4.0 / 1.09],
    ]
    np.testing.assert_allclose(jac(point).full(), expected, rtol=1e-12)


def test_a_cached_library_needs_no_lock_and_a_failing_lock_only_costs_the_lock(function, cache, monkeypatch):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    compiled.compile_function(function)

    def read_only(_library):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(compiled, "_locked", read_only)
    hit = compiled.compile_function(function)  # a read-only cache still serves what it holds
    assert hit.compiled and hit.cache_hit
    monkeypatch.undo()
    monkeypatch.setenv("NLMPC_MJ_CACHE", str(cache))

    def no_locks(*_args):
        raise OSError(37, "No locks available")

    monkeypatch.setattr(compiled.fcntl, "flock", no_locks)
    y = ca.SX.sym("x", 3)
    fresh = compiled.compile_function(ca.Function("probe", [y], [ca.vertcat(y[1], y[0] ** 2)]))
    assert fresh.compiled and not fresh.cache_hit  # built without a lock


@pytest.mark.parametrize("variable", ["CC", "CFLAGS"])
def test_an_unparsable_cc_or_cflags_falls_back_with_a_reason(function, cache, monkeypatch, variable):
    monkeypatch.setenv(variable, "gcc 'unclosed")
    result = compiled.compile_function(function)
    assert not result.compiled and result.reason.startswith("cannot parse $CC or $CFLAGS")
