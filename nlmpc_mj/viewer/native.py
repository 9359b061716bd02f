"""``nlmpc-mj view DIR|FILE.rrd``: the recording in Rerun's native viewer (the ``rerun`` binary of rerun-sdk), or,
where it cannot open a window, one line saying how to serve it to a browser instead (``--web``)."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

from nlmpc_mj.errors import NlmpcMjError

DISPLAY_VARIABLES = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")
"""What the viewer's windowing (winit) looks for on Linux and the BSDs: an X11 display or a Wayland compositor."""


class ViewerError(NlmpcMjError):
    """The native viewer cannot show the recording here (no display, no viewer binary, or the viewer failed).
    The message is one line and says how to view it in a browser instead; the CLI exits with status 1."""


def has_display(environ: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a window can be opened (default: in this process' environment, on this platform): always on macOS
    and Windows; elsewhere one of :data:`DISPLAY_VARIABLES` must be set (and not empty)."""
    platform = sys.platform if platform is None else platform
    if platform == "darwin" or platform.startswith(("win", "cygwin")):
        return True
    env = os.environ if environ is None else environ
    return any(env.get(name) for name in DISPLAY_VARIABLES)


def web_command(shown: str) -> str:
    """The command that serves the recording ``shown`` (as the user named it) to a browser."""
    return f"nlmpc-mj view {shlex.quote(shown)} --web"


def viewer_binary() -> str | None:
    """The ``rerun`` viewer binary: on the PATH, or beside this Python (a virtual environment not activated)."""
    beside = Path(sys.executable).parent / "rerun"
    return shutil.which("rerun") or (str(beside) if beside.is_file() else None)


def open_native(recording: Path, shown: str) -> int:
    """Open ``recording`` in the native viewer and wait until it is closed; 0 when it closes normally.

    Args:
        recording: The .rrd file.
        shown: The recording as the user named it (a run directory or the file), for the ``--web`` hint.

    Raises:
        ViewerError: there is no display (decided before starting anything), no viewer binary, or the viewer
            exited with a failure (its own message is printed above ours).
    """
    hint = f"to view it in a browser instead: {web_command(shown)}"
    if not has_display():
        unset = ", ".join(DISPLAY_VARIABLES)
        raise ViewerError(f"no display to open the Rerun viewer on (none of {unset} is set); {hint}")
    exe = viewer_binary()
    if exe is None:
        raise ViewerError(f"the Rerun viewer (the 'rerun' binary of rerun-sdk) is not installed; {hint}")
    status = subprocess.call([exe, str(recording)])
    if status != 0:
        raise ViewerError(f"the Rerun viewer failed (exit status {status}, its message above); {hint}")
    return 0
