"""What a process does when it imports MuJoCo, for the fault tests (stdlib imports only: importing this module
imports no MuJoCo)."""

import subprocess
import sys


def mujoco_import() -> tuple[bool, bool, list]:
    """Import MuJoCo in this process; whether it was not imported before, whether glfw came with it, and the
    command lines of the child processes the import started."""
    fresh = "mujoco" not in sys.modules
    started: list = []
    real = subprocess.Popen.__init__

    def record(self, args, *rest, **kwargs):
        started.append(args)
        real(self, args, *rest, **kwargs)

    subprocess.Popen.__init__ = record
    try:
        import mujoco  # noqa: F401
    finally:
        subprocess.Popen.__init__ = real
    return fresh, "glfw" in sys.modules, started
