"""Writing a run's outputs: metrics.json (with its provenance), trajectory.csv, figure.png and, for a run
ended by an unexpected exception, error.txt (its traceback), each written atomically."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from nlmpc_mj.errors import OutputError
from nlmpc_mj.provenance import provenance
from nlmpc_mj.result import Result

TRAJECTORY_COLUMNS = ["t", "x", "y", "theta", "u", "w", "x_ref", "y_ref", "theta_ref", "solve_ms", "status"]
ESTIMATE_COLUMNS = ["x_meas", "y_meas", "theta_meas", "x_est", "y_est", "theta_est"]
"""trajectory.csv's columns after TRAJECTORY_COLUMNS in a run with an estimator or delay compensation: the
measured pose, the pose the controller was given, then one column per estimated parameter."""


def prepare_output_dir(path: Path) -> Path:
    """Check that ``path`` can hold a run's outputs without creating it; raise OutputError if not.

    The directory is created only when the first output is written, so that bad input leaves
    nothing behind.
    """
    path = Path(path)
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OutputError(f"{probe}: exists and is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{probe}: not writable")
    try:  # os.access says yes to root everywhere, and of a file system that refuses files (/proc)
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".nlmpc-mj-probe.")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise OutputError(f"{probe}: not writable ({exc.strerror})") from None
    return path


def prepare_output_file(path: Path) -> Path:
    """Check that the file ``path`` can be written (its folder exists or can be made); raise OutputError if not."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a directory")
    prepare_output_dir(path.parent)
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{path}: not writable")
    return path


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename: never half-written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def metrics_json(metrics: Mapping[str, object]) -> bytes:
    """metrics.json's bytes (NaN and infinity written as null)."""
    return (json.dumps(_clean(metrics), indent=2) + "\n").encode()


def trajectory_csv(result: Result) -> bytes:
    """trajectory.csv's bytes: one row per control step."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    c = result.control
    names = list(c.estimates[0].parameters) if c.estimates else []
    writer.writerow(TRAJECTORY_COLUMNS + (ESTIMATE_COLUMNS + names if c.estimates else []))
    rows = zip(c.t, c.pose, c.command, c.ref, c.solve_ms(), c.status(), strict=False)
    for k, (t, pose, cmd, ref, ms, status) in enumerate(rows):
        row = [repr(float(v)) for v in [t, *pose, *cmd, *ref]] + ["" if np.isnan(ms) else f"{ms:.6f}", status]
        if k < len(c.estimates):
            est = c.estimates[k]
            values = [*c.measured[k], *est.state, *(est.parameters[n] for n in names)]
            row += [repr(float(v)) for v in values]
        writer.writerow(row)
    return buffer.getvalue().encode()


ERROR_FILE = "error.txt"
"""The traceback of the exception that ended a run (status "error"), beside metrics.json."""


def write_outputs(result: Result, out_dir: Path, figure: bool = True) -> list[Path]:
    """Write metrics.json, trajectory.csv, (optionally) figure.png and, if an unexpected exception ended the
    run, error.txt (its traceback) into ``out_dir``; an error.txt of an earlier run there is removed.

    metrics.json is the run's metrics plus a ``provenance`` entry (nlmpc_mj.provenance: the versions, git
    commit, Python and platform that produced it); ``result.metrics`` itself is left without it.
    """
    out_dir = Path(out_dir)
    written = []
    metrics = {**result.metrics, "provenance": provenance()}
    for name, data in (("trajectory.csv", trajectory_csv(result)), ("metrics.json", metrics_json(metrics))):
        write_atomic(out_dir / name, data)
        written.append(out_dir / name)
    if result.traceback is not None:
        write_atomic(out_dir / ERROR_FILE, result.traceback.encode())
        written.append(out_dir / ERROR_FILE)
    else:
        (out_dir / ERROR_FILE).unlink(missing_ok=True)  # not this run's
    if figure:
        from nlmpc_mj.outputs.figure import figure_png

        write_atomic(out_dir / "figure.png", figure_png(result))
        written.append(out_dir / "figure.png")
    return written


def _clean(value: object) -> object:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
