"""The small sweep the robustness tests share, and helpers to run it in this process."""

from concurrent.futures import Future

from nlmpc_mj.robustness.runner import read_results, run_sweep
from nlmpc_mj.robustness.spec import trials

SWEEP = """
name = "small"
base = "paper/fig07_exponential"
seed = 3
set = { duration = 2.0 }
[controllers]
exp = {}
const = { "controller.weight_growth" = 1.0 }
[grid]
"plant.mismatch.sensor_noise_std" = [[0.0, 0.0, 0.0], [0.02, 0.02, 0.04]]
[montecarlo]
trials = 2
[montecarlo.keys]
"plant.mismatch.measurement_delay" = { dist = "uniform", low = 0.0, high = 0.1 }
"""
"""Two controllers, a 2-point grid and 2 draws on fig. 7 (2 s, kinematic): 8 trials, about 0.1 s in all."""
TIMING = {"wall_time", "real_time_factor", "physics_time", "solver_time", "other_time"}
"""results.csv columns that measure wall time (they differ between any two runs)."""


def sweep_command(path, out, *extra):
    """``nlmpc-mj sweep PATH --out OUT --workers 2 --rrd none`` as a subprocess command, in this interpreter."""
    import sys

    return [
        sys.executable,
        "-m",
        "nlmpc_mj.cli",
        "sweep",
        str(path),
        "--out",
        str(out),
        "--workers",
        "2",
        "--rrd",
        "none",
        *extra,
    ]


class Inline:
    """An executor that runs each task at once, in this process."""

    def submit(self, fn, *args):
        f = Future()
        f.set_result(fn(*args))
        return f


def run(sweep, pool, results, todo=None):
    """Run ``todo`` (default: every trial) of ``sweep`` on ``pool`` into ``results``; its rows by index."""
    run_sweep(sweep, trials(sweep) if todo is None else todo, pool, results, "none")
    return sorted(read_results(results), key=lambda r: r["index"])


def comparable(rows):
    """Rows without their wall-time columns."""
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def margin_sweep(tmp_path, replicates: int, pass_rate: float, high: float, resolution: float):
    """The small sweep with a measurement-delay [margin] instead of its grid and draws."""
    path = tmp_path / "m.toml"
    path.write_text(
        SWEEP.split("[grid]")[0].replace("seed = 3", f"seed = 3\nreplicates = {replicates}")
        + f'[margin]\npass_rate = {pass_rate}\n"plant.mismatch.measurement_delay" = '
        f"{{ nominal = 0.0, low = 0.0, high = {high}, resolution = {resolution} }}\n"
    )
    return path
