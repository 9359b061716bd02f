"""Running sweeps: trials in a process pool (or on a Dask cluster), results.csv written as they finish.

Only plain data crosses process boundaries: each worker builds its own controller and plant from the
config. A trial that raises or blows up is a row with its reason; the sweep goes on.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any

from nlmpc_mj.errors import OutputError
from nlmpc_mj.robustness.spec import Sweep, Trial, linked

METRIC_COLUMNS = [
    "status",
    "passed",
    "failure_reason",
    "error",
    "integrated_error",
    "integrated_position_error",
    "final_position_error",
    "final_heading_error",
    "settling_time",
    "solver_failures",
    "steps",
    "max_abs_u",
    "max_abs_w",
    "input_bound_violations",
    "wheel_slip_max",
    "wheel_slip_mean",
    "max_roll",
    "max_pitch",
    "tipped",
    "tracking_rms_u",
    "tracking_rms_w",
    "computation_overruns",
    "real_time_factor",
    "wall_time",
    "physics_time",
    "solver_time",
    "other_time",
]
SINGLE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def columns(sweep: Sweep) -> list[str]:
    """results.csv's header: trial identity, the swept keys, the metrics."""
    keys = list(dict.fromkeys(real for k in [*sweep.grid, *sweep.montecarlo] for real in linked(k)))
    perturbed = [] if sweep.replicate is None else ["initial_state", "initial_input"]
    return ["index", "controller", "level", "replicate", "seed", *keys, *perturbed, *METRIC_COLUMNS]


def run_trial(base: str, overrides: list[str], trial: dict[str, Any], bound: float, rrd: str | None) -> dict[str, Any]:
    """Run one trial in this process and return its results.csv row (never raises for a trial's sake).

    Args:
        base: The base experiment's path.
        overrides: ``KEY=VALUE`` overrides of the trial (controller, mismatch, seed).
        trial: The trial's identity (index, controller, level, params, seed; replicate and perturbation
            if it has them).
        bound: The pass criterion's final position error in [m].
        rrd: Path of a recording to write, or None.
    """
    from nlmpc_mj.config.load import load_config
    from nlmpc_mj.loop import run_experiment
    from nlmpc_mj.robustness.spec import PassCriterion

    row: dict[str, Any] = {k: trial[k] for k in ("index", "controller", "level", "seed")}
    row["replicate"] = trial.get("replicate", 0)
    row.update(trial["params"])
    row.update(trial.get("perturbation", {}))
    try:
        cfg = load_config(base, overrides)
        logger = None
        if rrd is not None:
            from nlmpc_mj.loggers.rerun_logger import RerunLogger, Sink

            logger = RerunLogger(Sink(save=Path(rrd)), trial=trial["index"])
        metrics = run_experiment(cfg, logger).metrics
    except Exception as exc:  # a broken trial is a result, not the end of the sweep
        row.update(status="error", passed=False, error=f"{type(exc).__name__}: {exc}")
        return row
    row.update(_flatten(metrics))
    row["passed"] = PassCriterion(bound).passed(metrics)
    return row


def _flatten(m: Mapping[str, Any]) -> dict[str, Any]:
    slip = m.get("wheel_slip") or {}
    rms = m.get("command_tracking_rms") or [None, None]
    split = m.get("time_split") or {}
    return {
        "status": m["status"],
        "failure_reason": m["failure_reason"] or "",
        "error": "",
        "integrated_error": m["integrated_error"],
        "integrated_position_error": m.get("integrated_position_error"),
        "final_position_error": m["final_position_error"],
        "final_heading_error": m["final_heading_error"],
        "settling_time": m["settling_time"],
        "solver_failures": m["solver_failures"],
        "steps": m["steps"],
        "max_abs_u": m["max_abs_input"][0],
        "max_abs_w": m["max_abs_input"][1],
        "input_bound_violations": m["input_bound_violations"],
        "wheel_slip_max": slip.get("max"),
        "wheel_slip_mean": slip.get("mean"),
        "max_roll": m.get("max_roll"),
        "max_pitch": m.get("max_pitch"),
        "tipped": m.get("tipped", False),
        "tracking_rms_u": rms[0],
        "tracking_rms_w": rms[1],
        "computation_overruns": m.get("computation_overruns", 0),
        "real_time_factor": m["real_time_factor"],
        "wall_time": m["wall_time"],
        "physics_time": split.get("physics"),
        "solver_time": split.get("solver"),
        "other_time": split.get("other"),
    }


@contextlib.contextmanager
def executor(workers: int, cluster: str | None = None, timeout: float = 10.0) -> Iterator[Executor]:
    """A local process pool (single-threaded BLAS in the workers), or a Dask cluster's executor.

    Args:
        workers: Local worker processes (ignored with a cluster).
        cluster: A Dask scheduler address, e.g. ``tcp://127.0.0.1:8786``.
        timeout: Seconds to wait for the cluster before giving up.
    """
    if cluster is not None:
        try:
            from distributed import Client
        except ImportError:
            raise OutputError("--cluster needs the [cluster] extra: pip install 'nlmpc-mj[cluster]'") from None
        try:
            client = Client(cluster, timeout=f"{timeout}s")
        except (OSError, TimeoutError) as exc:
            raise OutputError(f"cannot reach the Dask cluster at {cluster} within {timeout:g} s: {exc}") from None
        try:
            yield client.get_executor()
        finally:
            client.close()
        return
    saved = {k: os.environ.get(k) for k in SINGLE_THREAD}
    os.environ.update(SINGLE_THREAD)  # inherited by the workers; this process has its pools already
    try:
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_ignore_sigint) as pool:
            yield pool
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the main process, which stops the sweep and keeps finished rows."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def completed_indices(results: Path) -> set[int]:
    """Trial indices already finished in a results.csv (for --resume); interrupted rows are rerun."""
    if not results.exists():
        return set()
    with results.open(newline="") as handle:
        return {
            int(row["index"])
            for row in csv.DictReader(handle)
            if row.get("index", "").isdigit()
            and row.get("status") != "interrupted"
            and not row.get("error", "").startswith("worker failed")
        }


def run_sweep(
    sweep: Sweep,
    todo: list[Trial],
    pool: Executor,
    results: Path,
    rrd_mode: str = "failed",
    progress: Callable[[dict[str, Any]], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[dict[str, Any]]:
    """Run ``todo`` on ``pool``, appending each finished row to ``results`` at once.

    An interrupted sweep (KeyboardInterrupt, or ``should_stop`` turning True) loses only the trials in
    flight: pending trials are cancelled and KeyboardInterrupt is raised. With ``rrd_mode`` "failed", every trial
    records and the passing trials' recordings are deleted; "all" keeps them; "none" records nothing.
    """
    header = columns(sweep)
    new_file = not results.exists() or results.stat().st_size == 0
    rrd_dir = results.parent / "rrd"
    if rrd_mode != "none":
        rrd_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    with results.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=header, extrasaction="ignore")
        if new_file:
            writer.writeheader()
            handle.flush()
        futures: dict[Future, Trial] = {}
        for trial in todo:
            rrd = (
                None if rrd_mode == "none" else str(rrd_dir / f"{sweep.name}-{trial.index:05d}-{trial.controller}.rrd")
            )
            futures[
                pool.submit(
                    run_trial,
                    str(sweep.base),
                    trial.overrides(sweep),
                    asdict(trial),
                    sweep.criterion.final_position_error,
                    rrd,
                )
            ] = trial
        try:
            for future in as_completed(futures):
                trial = futures[future]
                try:
                    row = future.result()
                except Exception as exc:  # the worker itself died
                    row = {
                        **{k: getattr(trial, k) for k in ("index", "controller", "level", "replicate", "seed")},
                        **trial.params,
                        **trial.perturbation,
                        "status": "error",
                        "passed": False,
                        "error": f"worker failed: {type(exc).__name__}: {exc}",
                    }
                if row.get("status") != "interrupted":  # an interrupted trial is not a result
                    writer.writerow({k: _cell(row.get(k)) for k in header})
                    handle.flush()
                if rrd_mode == "failed" and row.get("passed"):
                    Path(rrd_dir / f"{sweep.name}-{trial.index:05d}-{trial.controller}.rrd").unlink(missing_ok=True)
                rows.append(row)
                if progress is not None:
                    progress(row)
                if should_stop is not None and should_stop():
                    raise KeyboardInterrupt
        except KeyboardInterrupt:
            for future in futures:
                future.cancel()
            raise
    return rows


def read_results(results: Path) -> list[dict[str, Any]]:
    """results.csv as rows with numbers parsed."""
    with results.open(newline="") as handle:
        return [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float) and not math.isfinite(value):
        return ""
    if isinstance(value, list):
        return repr(value)
    return value


def _parse(text: str) -> Any:
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text
