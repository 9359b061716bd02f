"""CasADi Functions compiled to C with the system's compiler, cached on disk between runs.

A Function's generated C source, the compiler (command, flags, version), the machine and CasADi's
version make the cache key (``-march=native`` in ``$CFLAGS`` would tie a shared cache to one CPU).
The shared library is stored under that key in the cache directory (``$NLMPC_MJ_CACHE``, else
``$XDG_CACHE_HOME/nlmpc-mj/compiled``, else ``~/.cache/nlmpc-mj/compiled``) with the SHA-256 of its
bytes beside it, and loaded with ``casadi.external``. A library whose bytes do not match (truncated,
overwritten) or that does not load is rebuilt. Without a compiler, or when compiling fails, the
interpreted Function is used and the reason is recorded in :data:`fallbacks` (and printed once per
reason).
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

try:  # POSIX: one process compiles a key while the others wait for it
    import fcntl
except ImportError:  # pragma: no cover - Windows: concurrent builds of one key are wasted, not wrong
    _HAVE_FCNTL = False
else:
    _HAVE_FCNTL = True

FLAGS = ("-fPIC", "-shared")
DEFAULT_CFLAGS = "-O2"
COMPILE_TIMEOUT = 600.0
"""Seconds before a compile is abandoned (then the Function runs interpreted)."""
fallbacks: list[str] = []
"""Why a Function ran interpreted, one entry per fallback (for tests and reports)."""
_warned: set[str] = set()


@dataclass(frozen=True)
class Compiled:
    """The outcome of :func:`compile_function`.

    Attributes:
        function: The compiled Function, or the original one after a fallback.
        compiled: Whether ``function`` runs compiled code.
        cache_hit: Whether the library came from the cache (no compiler run).
        reason: Why it fell back, else None.
    """

    function: ca.Function
    compiled: bool
    cache_hit: bool
    reason: str | None = None


def cache_dir() -> Path:
    """Where compiled libraries are kept."""
    if os.environ.get("NLMPC_MJ_CACHE"):
        return Path(os.environ["NLMPC_MJ_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "nlmpc-mj" / "compiled"


def compiler() -> list[str] | None:
    """The C compiler command: ``$CC`` if set (it may hold arguments), else cc or gcc on PATH.

    Raises:
        ValueError: ``$CC`` does not parse as a shell command (an unclosed quote).
    """
    if os.environ.get("CC"):
        command = shlex.split(os.environ["CC"])
        return command if command and shutil.which(command[0]) else None
    for name in ("cc", "gcc"):
        if shutil.which(name):
            return [name]
    return None


def cflags() -> list[str]:
    """Optimisation flags: ``$CFLAGS`` if set, else -O2 (ValueError if it does not parse)."""
    return shlex.split(os.environ.get("CFLAGS", DEFAULT_CFLAGS))


def environment() -> tuple:
    """What decides whether and how Functions compile here: the compiler's path, version and flags,
    and the cache directory (for callers that keep compiled Functions per process)."""
    try:
        command = compiler()
        flags = tuple(cflags())
    except ValueError as exc:
        return ("unparsable", str(exc), os.environ.get("CC"), os.environ.get("CFLAGS"))
    if command is None:
        return (None, os.environ.get("CC"))
    return (shutil.which(command[0]), *command[1:], _compiler_version(tuple(command)), flags, str(cache_dir()))


@functools.cache
def _compiler_version(command: tuple[str, ...]) -> str:
    try:
        run = subprocess.run(
            [*command, "--version"],
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            errors="replace",
            timeout=10,
        )
        return run.stdout.strip().splitlines()[0] if run.stdout.strip() else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def compile_function(function: ca.Function, with_jacobian: bool = False) -> Compiled:
    """``function`` compiled (or loaded from the cache); the interpreted one if that is not possible.

    Args:
        function: An SX Function.
        with_jacobian: Also compile its Jacobian (``jac_<name>``), which CasADi then uses for the
            derivatives of the loaded Function (without it, they would need finite differences).
    """
    try:
        command, flags = compiler(), cflags()
    except ValueError as exc:
        return _fallback(function, f"cannot parse $CC or $CFLAGS: {exc}")
    if command is None:
        reason = f"$CC ({os.environ['CC']}) not found on PATH" if os.environ.get("CC") else "no C compiler on PATH"
        return _fallback(function, reason)
    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    generator.add(function)
    if with_jacobian:
        generator.add(function.jacobian())
    source = generator.dump()
    build = [*command, *flags, *FLAGS]
    # casadi/__init__.pyi omits __version__, which casadi/__init__.py sets at import.
    version: str = ca.__version__  # type: ignore[attr-defined]
    parts = [source, *build, _compiler_version(tuple(command)), version, sys.platform, platform.machine()]
    key = hashlib.sha256("\0".join(parts).encode()).hexdigest()
    library = cache_dir() / f"{function.name()}_{key[:20]}.so"
    if _intact(library) and (cached := _load(function, library)) is not None:
        return Compiled(cached, compiled=True, cache_hit=True)  # a hit needs no lock: files are replaced whole
    try:
        with _locked(library):
            # Another process may have built it while this one waited; an intact library that does
            # not load (built elsewhere?) is rebuilt.
            if _intact(library) and (cached := _load(function, library)) is not None:
                return Compiled(cached, compiled=True, cache_hit=True)
            failure = _build(source, build, library, function.name())
            if failure is not None:
                return _fallback(function, failure)
            try:
                return Compiled(ca.external(function.name(), str(library)), compiled=True, cache_hit=False)
            except RuntimeError as exc:
                return _fallback(function, f"cannot load {library.name}: {_load_error(str(exc))}")
    except OSError as exc:
        return _fallback(function, f"cannot write the compile cache {library.parent}: {exc.strerror}")


def _load(function: ca.Function, library: Path) -> ca.Function | None:
    """The library's Function, or None if it does not load."""
    try:
        return ca.external(function.name(), str(library))
    except RuntimeError:
        return None


def _intact(library: Path) -> bool:
    """Whether ``library`` exists and its bytes match the digest written beside it."""
    digest = library.with_suffix(".sha256")
    try:
        return hashlib.sha256(library.read_bytes()).hexdigest() == digest.read_text().strip()
    except OSError:
        return False


def _build(source: str, build: list[str], library: Path, name: str) -> str | None:
    """Compile ``source`` into ``library`` (and its digest) atomically; the reason on failure, else None."""
    print(f"note: compiling {name} to C (once; cached in {library.parent})", file=sys.stderr)
    with tempfile.TemporaryDirectory(dir=library.parent, prefix=".build-") as tmp:
        src, out = Path(tmp) / "source.c", Path(tmp) / "library.so"
        src.write_text(source)
        try:
            run = subprocess.run(
                [*build, str(src), "-o", str(out), "-lm"],
                stdin=subprocess.DEVNULL,
                capture_output=True,
                text=True,
                errors="replace",
                timeout=COMPILE_TIMEOUT,
            )
        except subprocess.TimeoutExpired:
            return f"{build[0]} took longer than {COMPILE_TIMEOUT:.0f} s"
        except OSError as exc:
            return f"cannot run {build[0]}: {exc.strerror}"
        if run.returncode != 0:
            return f"{build[0]} failed ({run.returncode}): {_last_line(run.stderr) or 'no output'}"
        digest = Path(tmp) / "library.sha256"
        digest.write_text(hashlib.sha256(out.read_bytes()).hexdigest() + "\n")
        # Library first, then its digest: a reader that sees the new digest also sees the new library.
        os.replace(out, library)
        os.replace(digest, library.with_suffix(".sha256"))
    return None


@contextmanager
def _locked(library: Path):
    """Hold an exclusive lock on ``library``'s key while checking, building and loading it.

    Where locks are not available (some network file systems) or the lock file cannot be opened, it
    goes on without one: concurrent builds of one key then repeat work but stay correct, since each
    writes to its own temporary folder and replaces the library whole.
    """
    library.parent.mkdir(parents=True, exist_ok=True)
    handle = None
    if _HAVE_FCNTL:
        try:
            handle = open(library.with_suffix(".lock"), "a")  # noqa: SIM115 - closed in finally
            fcntl.flock(handle, fcntl.LOCK_EX)
        except OSError:
            if handle is not None:
                handle.close()
            handle = None
    try:
        yield
    finally:
        if handle is not None:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()


def _load_error(message: str) -> str:
    """The loader's own error from CasADi's message (its last line is a retry with another path)."""
    for line in message.splitlines():
        if "Error code:" in line:
            return line.split("Error code:", 1)[1].strip()[:160]
    return _last_line(message)


def _last_line(text: str) -> str:
    lines = text.strip().splitlines()
    return lines[-1][:160] if lines else ""


def _fallback(function: ca.Function, reason: str) -> Compiled:
    fallbacks.append(reason)
    if reason not in _warned:
        _warned.add(reason)
        print(f"warning: running {function.name()} interpreted: {reason}", file=sys.stderr)
    return Compiled(function, compiled=False, cache_hit=False, reason=reason)
