"""Reading experiment files: TOML parsed with one-line errors, and experiments found by name or path."""

from __future__ import annotations

import difflib
import re
import tomllib
from pathlib import Path
from typing import Any

from nlmpc_mj.config.experiments import is_sweep, list_experiments, list_sweeps, resolve_experiment
from nlmpc_mj.errors import ConfigError

__all__ = ["find_experiment", "read_toml"]


def read_toml(path: str | Path, text: str | None = None) -> dict[str, Any]:
    """A TOML file's tables, or ConfigError naming the file: missing, unreadable or not valid TOML.

    Args:
        path: The file (only named in errors when ``text`` is given).
        text: The file's contents, if already read.
    """
    source = str(path)
    if text is None:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(source, "", "file not found") from None
        except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
            raise ConfigError(source, "", f"cannot read: {exc.__class__.__name__}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "", f"not valid TOML: {exc}") from None


def find_experiment(name_or_path: str) -> Path:
    """The file of a path or an experiment name (:func:`resolve_experiment`), or ConfigError naming the close
    experiment names when there is none."""
    path = resolve_experiment(name_or_path)
    if (path.is_file() and is_sweep(path)) or name_or_path in list_sweeps():
        raise ConfigError(
            name_or_path, "", f"is a sweep file, not an experiment: run it with nlmpc-mj sweep {name_or_path}"
        )
    if path.exists():
        return path
    known = list_experiments()
    wanted = name_or_path.replace("\\", "/").removesuffix(".toml")
    # A path to a shipped file from elsewhere (the README's experiments/paper/... outside the checkout).
    tails = [n for n in known if wanted == n or wanted.endswith("/" + n)]
    if tails:
        hint = f"; the shipped experiment is loaded by name: {tails[0]!r}"
    else:
        close = _close_names(wanted, list(known))
        hint = f"; close experiment names: {', '.join(close)}" if close else ""
        hint += " ('nlmpc-mj list' lists them all)"
    problem = "file not found" if path.suffix == ".toml" else "no such file or experiment name"
    raise ConfigError(name_or_path, "", problem + hint)


def _close_names(wanted: str, names: list[str]) -> list[str]:
    """Up to 4 experiment names close to ``wanted``: those it begins (fig7 for fig07_...), else difflib's."""

    def norm(name: str) -> str:
        return re.sub(r"(?<!\d)0+(\d)", r"\1", name.lower())

    target, stem = norm(wanted), norm(Path(wanted).name)
    starts = [n for n in names if norm(n).startswith(target)]
    starts += [n for n in names if norm(Path(n).name).startswith(stem)]
    if starts:
        return list(dict.fromkeys(starts))[:4]
    by_stem = {Path(n).name: n for n in names}
    similar = difflib.get_close_matches(wanted, names, n=4, cutoff=0.6)
    similar += [by_stem[s] for s in difflib.get_close_matches(Path(wanted).name, list(by_stem), n=4, cutoff=0.6)]
    return list(dict.fromkeys(similar))[:4]
