"""CasADi Functions compiled to C with the system's compiler, cached on disk between runs.

A Function's generated C source, the compiler command and CasADi's version make the cache key; the
shared library is stored under that key in the cache directory (``$NLMPC_MJ_CACHE``, else
``$XDG_CACHE_HOME/nlmpc-mj/compiled``, else ``~/.cache/nlmpc-mj/compiled``) and loaded with
``casadi.external``. Without a compiler, or when compiling fails, the interpreted Function is used
and the reason is recorded in :data:`fallbacks` (and printed once per reason).
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

FLAGS = ("-O2", "-fPIC", "-shared")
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
    """The C compiler command: ``$CC`` if set, else cc or gcc on PATH; None if there is none."""
    if os.environ.get("CC"):
        command = shlex.split(os.environ["CC"])
        return command if command and shutil.which(command[0]) else None
    for name in ("cc", "gcc"):
        if shutil.which(name):
            return [name]
    return None


def compile_function(function: ca.Function, with_jacobian: bool = False) -> Compiled:
    """``function`` compiled (or loaded from the cache); the interpreted one if that is not possible.

    Args:
        function: An SX Function.
        with_jacobian: Also compile its Jacobian (``jac_<name>``), which CasADi then uses for the
            derivatives of the loaded Function (without it, they would need finite differences).
    """
    command = compiler()
    if command is None:
        return _fallback(function, "no C compiler on PATH")
    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    generator.add(function)
    if with_jacobian:
        generator.add(function.jacobian())
    source = generator.dump()
    key = hashlib.sha256("\0".join([source, *command, *FLAGS, ca.__version__, sys.platform]).encode()).hexdigest()
    library = cache_dir() / f"{function.name()}_{key[:20]}.so"
    hit = library.is_file()
    if not hit:
        reason = _build(source, command, library)
        if reason is not None:
            return _fallback(function, reason)
    try:
        return Compiled(ca.external(function.name(), str(library)), compiled=True, cache_hit=hit)
    except RuntimeError as exc:  # a corrupt or foreign library: run interpreted, say why
        return _fallback(function, f"cannot load {library.name}: {str(exc).strip().splitlines()[-1][:160]}")


def _build(source: str, command: list[str], library: Path) -> str | None:
    """Compile ``source`` into ``library`` atomically; the reason on failure, else None."""
    try:
        library.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
            src, out = Path(tmp) / "source.c", Path(tmp) / "library.so"
            src.write_text(source)
            run = subprocess.run([*command, *FLAGS, str(src), "-o", str(out), "-lm"], capture_output=True, text=True)
            if run.returncode != 0:
                last = (run.stderr.strip().splitlines() or ["no output"])[-1]
                return f"{command[0]} failed ({run.returncode}): {last[:160]}"
            os.replace(out, library)  # atomic: parallel workers never load a half-written library
    except OSError as exc:
        return f"cannot write the compile cache {library.parent}: {exc.strerror}"
    return None


def _fallback(function: ca.Function, reason: str) -> Compiled:
    fallbacks.append(reason)
    if reason not in _warned:
        _warned.add(reason)
        print(f"warning: running {function.name()} interpreted: {reason}", file=sys.stderr)
    return Compiled(function, compiled=False, cache_hit=False, reason=reason)
