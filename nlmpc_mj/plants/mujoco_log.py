"""MuJoCo's warning messages: counted per plant, never printed one per occurrence, no MUJOCO_LOG.TXT.

MuJoCo reports a warning by calling its warning handler, whose default prints it to the console and appends
it to MUJOCO_LOG.TXT in the working folder. :func:`install` replaces that handler, once per process, with one
that counts each message for the plant stepping on this thread (:class:`Capture`), so that a blow-up's
hundreds of "Linesearch objective is not convex" become a count in metrics.json.

Two kinds of message reach the handler:

- the warnings MuJoCo also counts in ``mjData.warning`` (bad qpos, qvel, qacc, ctrl, a singular inertia, full
  arenas): MuJoCo calls the handler only at the first occurrence of each, and the counters hold every one, so
  these are counted from the counters (the plant's ``physics_warnings``) and :func:`message_key` skips them;
- the others (the constraint solver's "Linesearch objective is not convex", ...), which have no counter: the
  handler counts them by message (:class:`Capture`), every occurrence.

A message outside any capture (MuJoCo used outside a plant) is printed to stderr as MuJoCo would have, so that
nothing is lost.
"""

from __future__ import annotations

import re
import sys
import threading
from collections import Counter

import mujoco

MAX_KINDS = 20
"""Distinct messages kept per capture; the rest are counted under :data:`OTHER`."""
OTHER = "other MuJoCo warnings"
_TIME = re.compile(r"\s*Time = [-+0-9.eE]+\.?\s*$")
_local = threading.local()
_lock = threading.Lock()
_installed = False


def _counted_templates() -> list[re.Pattern[str]]:
    """The texts of the warnings mjData.warning counts, with their index (a DOF, an actuator) as a pattern."""
    out = []
    for name, value in mujoco.mjtWarning.__members__.items():
        if name == "mjNWARNING":
            continue
        text = mujoco.mju_warningText(int(value), 7)
        out.append(re.compile(re.escape(text).replace("7", r"\d+") + r"$"))
    return out


_COUNTED = _counted_templates()


def message_key(message: str) -> str | None:
    """The name a message is counted under (its text without MuJoCo's ``Time = ...``), or None for a warning
    that mjData.warning counts."""
    text = _TIME.sub("", message.strip())
    if any(t.match(text) for t in _COUNTED):
        return None
    return text


def install() -> None:
    """Route MuJoCo's warnings to :class:`Capture` (idempotent), and stop MuJoCo's default handler writing
    MUJOCO_LOG.TXT for what still reaches it (its errors, which the bindings raise as exceptions)."""
    global _installed
    with _lock:
        if _installed:
            return
        mujoco.set_mju_user_warning(on_warning)
        config_type = getattr(mujoco, "MjLogConfig", None)  # MuJoCo >= 4.0
        if config_type is not None:
            config = config_type.get()
            config.logto_file = False
            config.set()
        _installed = True


def on_warning(message: str) -> None:
    """MuJoCo's warning handler (installed by :func:`install`): counts ``message`` in this thread's capture,
    or prints it to stderr once, as MuJoCo would, where no plant is capturing."""
    key = message_key(message)
    if key is None:
        return
    capture: Capture | None = getattr(_local, "capture", None)
    if capture is None:
        print(f"MuJoCo warning: {message.strip()}", file=sys.stderr)
        return
    capture.add(key)


class Capture:
    """The warning messages of one plant: ``with capture:`` around its MuJoCo calls counts theirs."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self._outer: list[Capture | None] = []

    def add(self, key: str) -> None:
        if key not in self.counts and len(self.counts) >= MAX_KINDS:
            key = OTHER
        self.counts[key] += 1

    def __enter__(self) -> Capture:
        self._outer.append(getattr(_local, "capture", None))
        _local.capture = self
        return self

    def __exit__(self, *exc: object) -> None:
        _local.capture = self._outer.pop()
