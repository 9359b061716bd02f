"""What produced a result: the versions of nlmpc-mj and the libraries its numbers depend on, the git commit
of the checkout it ran from, Python and the platform.

Results move with the solver's settings and with library versions, so every output says which produced it:
metrics.json's ``provenance`` entry, a sweep's summary.md and the recording's ``provenance`` property.
:func:`provenance` is computed once per process (a sweep's trials do not pay for it again) and
:func:`version` is the one-line form for ``nlmpc-mj --version``.
"""

from __future__ import annotations

import functools
import importlib.metadata
import platform
import re
import shutil
import subprocess
from collections.abc import Mapping
from pathlib import Path

DISTRIBUTIONS = {
    "nlmpc_mj": "nlmpc-mj",
    "mujoco": "mujoco",
    "casadi": "casadi",
    "numpy": "numpy",
    "rerun_sdk": "rerun-sdk",
}
"""provenance()'s key for each distribution whose version it records, and the distribution's name."""
PACKAGE_DIR = Path(__file__).resolve().parent
"""The folder of the nlmpc_mj package this process imported."""
LOCK_NAME = "constraints.txt"
"""The lock: the versions the committed results were measured with (in the wheel beside the package's modules,
at the top of a checkout)."""


def provenance(refresh: bool = False) -> dict[str, str | bool | None]:
    """What produced this process's results (a new dict each call; computed once per process, or again with
    ``refresh``: the checkout's commit and dirty flag can change while a long process runs).

    Keys: ``nlmpc_mj``, ``mujoco``, ``casadi``, ``numpy``, ``rerun_sdk`` (installed versions, from
    importlib.metadata; None where one is not installed), ``git_commit`` (the full hash of HEAD of the git
    checkout the package runs from) and ``git_dirty`` (whether tracked files differ from it; untracked files
    do not count), both None where the package is not in a checkout (an installed wheel) or there is no
    ``git`` binary, ``python`` (the version, e.g. ``3.11.9``) and ``platform`` (``platform.platform()``).
    """
    if refresh:
        _provenance.cache_clear()
    return dict(_provenance())


@functools.cache
def _provenance() -> tuple[tuple[str, str | bool | None], ...]:
    entry: dict[str, str | bool | None] = {key: _version(dist) for key, dist in DISTRIBUTIONS.items()}
    entry["git_commit"], entry["git_dirty"] = _git(PACKAGE_DIR)
    entry["python"] = platform.python_version()
    entry["platform"] = platform.platform()
    return tuple(entry.items())


def version() -> str:
    """One line for ``nlmpc-mj --version``: e.g. ``nlmpc-mj 0.1.0 (git 1016490, dirty; mujoco 4.0.1, casadi
    3.8.2, numpy 2.4.6, rerun-sdk 0.46.1; Python 3.11.9 on Linux-6.1-x86_64)``."""
    p = provenance()
    git = ""
    if p["git_commit"]:
        git = f"git {str(p['git_commit'])[:7]}{', dirty' if p['git_dirty'] else ''}; "
    libraries = ", ".join(
        f"{dist} {p[key] or 'not installed'}" for key, dist in DISTRIBUTIONS.items() if key != "nlmpc_mj"
    )
    return f"nlmpc-mj {p['nlmpc_mj'] or 'unknown'} ({git}{libraries}; Python {p['python']} on {p['platform']})"


def summary_line(p: dict[str, str | bool | None] | None = None) -> str:
    """The provenance as one markdown line (summary.md); by default as it is now (``refresh``: a summary is
    written once, at the end of a sweep that may have run for hours)."""
    p = provenance(refresh=True) if p is None else p
    parts = [f"{dist} {p.get(key) or 'not installed'}" for key, dist in DISTRIBUTIONS.items()]
    if p.get("git_commit"):
        parts.append(
            f"git commit `{p['git_commit']}`{' (dirty: tracked files modified)' if p.get('git_dirty') else ''}"
        )
    else:
        parts.append("no git checkout")
    parts += [f"Python {p.get('python')}", f"platform `{p.get('platform')}`"]
    return ", ".join(parts)


def lock_file() -> Path | None:
    """The lock this package was released with: the wheel's copy, else the checkout's; None without either."""
    for candidate in (PACKAGE_DIR / LOCK_NAME, PACKAGE_DIR.parent / LOCK_NAME):
        if candidate.is_file():
            return candidate
    return None


@functools.cache
def locked_versions() -> dict[str, str]:
    """The lock's pins, by distribution name as pip normalises it (``rerun-sdk``); empty without a lock."""
    path = lock_file()
    if path is None:
        return {}
    pins: dict[str, str] = {}
    for line in path.read_text().splitlines():
        name, sep, pinned = line.split("#", 1)[0].strip().partition("==")
        if sep and name and pinned:
            pins[_normalise(name)] = pinned.strip()
    return pins


def off_lock(p: Mapping[str, str | bool | None] | None = None) -> dict[str, tuple[str | None, str]]:
    """The recorded libraries whose versions differ from the lock's: distribution -> (installed, locked).

    Args:
        p: A provenance entry (:func:`provenance`); by default this process's.
    """
    p = provenance() if p is None else p
    pins = locked_versions()
    out: dict[str, tuple[str | None, str]] = {}
    for key, dist in DISTRIBUTIONS.items():
        locked = pins.get(_normalise(dist))
        installed = p.get(key)
        if key != "nlmpc_mj" and locked is not None and installed != locked:
            out[dist] = (None if installed is None else str(installed), locked)
    return out


def lock_line(p: Mapping[str, str | bool | None] | None = None) -> str:
    """One markdown sentence on whether the results were produced with the lock's versions (summary.md)."""
    p = provenance(refresh=True) if p is None else p
    if not locked_versions():
        return "No lock (constraints.txt) found to compare the versions with."
    differing = off_lock(p)
    if not differing:
        return "The libraries are the lock's versions (constraints.txt)."
    parts = [f"{dist} {got or 'not installed'} (lock: {locked})" for dist, (got, locked) in differing.items()]
    return (
        "**Not the lock's versions** (constraints.txt): "
        + ", ".join(parts)
        + "; figures may differ from the committed results (docs/install.md)."
    )


def _normalise(distribution: str) -> str:
    """A distribution's name as pip compares them (PEP 503): lower case, runs of -, _ and . as one -."""
    return re.sub(r"[-_.]+", "-", distribution).lower()


def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def _git(package_dir: Path) -> tuple[str | None, bool | None]:
    """(HEAD's full hash, dirty) of the git checkout whose top level holds ``package_dir``; (None, None) where
    there is none (a wheel installed in site-packages, even inside some other repository) or no git."""
    git = shutil.which("git")
    if git is None:
        return None, None
    root = package_dir.parent

    def run(*args: str) -> str | None:
        try:
            proc = subprocess.run(
                [git, "-C", str(root), *args], capture_output=True, text=True, timeout=10, stdin=subprocess.DEVNULL
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return proc.stdout.strip() if proc.returncode == 0 else None

    found = run("rev-parse", "--show-toplevel", "HEAD")  # fails in a repository without commits
    lines = [] if found is None else found.splitlines()
    if len(lines) != 2 or Path(lines[0]).resolve() != root:
        return None, None
    commit = lines[1]
    status = run("status", "--porcelain", "--untracked-files=no")
    return commit, None if status is None else bool(status)
