"""Regenerate the region-of-attraction map (docs/attraction.md): every map's table, the figures, the counts.

    python experiments/falsification/attraction.py [--out DIR] [--workers N] [--maps NAME ...] [--report-only]

A map is a controller of :data:`nlmpc_mj.studies.attraction.CONTROLLERS` on a plant, from every start of
:func:`~nlmpc_mj.studies.attraction.grid_starts`; the NLMPC's maps are run again with
``controller.accept_suboptimal = true`` (``<controller>+accept_suboptimal``). Outputs in DIR (default
experiments/falsification/results/attraction/): ``<map>_<plant>.csv`` (a row per start), ``attraction.md``
(counts per class with Wilson 95% intervals, the first-sample solves of fig. 7's stalled starts),
``attraction_<plant>.png`` (a panel per map: each start an arrow along its heading from 0.12 m off its position,
coloured by its class) and ``wall_time.md`` (appended to by each run).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from nlmpc_mj import load_config
from nlmpc_mj.robustness.runner import executor
from nlmpc_mj.studies.attraction import (
    CLASSES,
    CONTROLLERS,
    PLANTS,
    Start,
    counts,
    first_sample,
    grid_starts,
    ipopt_first_status,
    ring_starts,
    run_map,
    start_config,
)

OPTION = "accept_suboptimal"
MPC_DURATION = 20.0
"""Run length of the NLMPC's starts [s]: from 3 m, its converging runs settle within 10 s."""
FEEDBACK_DURATION = 10.0
"""Run length of the feedback laws' starts [s]: the paper's figs. 3 and 4 (sampled at the plant's step, they cost
about 30 times an NLMPC run of the same length); Astolfi's x1 decays as exp(-t) (k = 1)."""
COLUMNS = (
    "x",
    "y",
    "theta",
    "distance",
    "class",
    "status",
    "final_position_error",
    "final_heading_error",
    "path",
    "solver_failures",
    "suboptimal",
    "first_status",
    "first_iterations",
    "first_u",
    "first_w",
    "error",
)
COLOURS = {"converged": "tab:green", "stalled": "tab:red", "other": "tab:orange", "failed": "k"}
DIAGNOSED = 6
"""fig. 7's stalled grid starts (kinematic) whose first sample attraction.md takes apart, after :data:`LATERAL`."""
LATERAL = Start(0.0, 2.0, math.pi / 2)
"""The rings' lateral start: 2 m beside the goal, heading across the line to it (docs/attraction.md)."""


STARTS = {"grid": grid_starts, "rings": ring_starts}
"""The start sets: the grid for every map, rings of 1 and 2 m (between the grid's radii) for :data:`RING_MAPS`."""
RING_MAPS = ("fig07_exponential", f"fig07_exponential+{OPTION}")


def csv_path(out: Path, name: str, plant: str, starts: str = "grid") -> Path:
    """Where a map's rows go."""
    return out / (f"{name}_{plant}.csv" if starts == "grid" else f"{name}_{plant}_{starts}.csv")


def map_names() -> list[str]:
    """Every map's name: the controllers, then the NLMPC's with the option."""
    mpc = [c for c in CONTROLLERS if not c.startswith(("fig03", "fig04"))]
    return [*CONTROLLERS, *(f"{c}+{OPTION}" for c in mpc)]


def run(
    out: Path, workers: int, maps: list[str], plants: list[str], fresh: bool = False, starts_name: str = "grid"
) -> list[str]:
    """Run ``maps`` on ``plants``, writing each map's CSV as it finishes (a map whose CSV is in ``out`` is kept
    unless ``fresh``); return the wall-time lines."""
    starts = STARTS[starts_name]()
    times = []
    feedback = ("fig03", "fig04")  # the slowest (sampled at the plant's step): last
    order = [n for n in maps if not n.startswith(feedback)] + [n for n in maps if n.startswith(feedback)]
    with executor(workers) as pool:
        for name in order:
            for plant in plants:
                path = csv_path(out, name, plant, starts_name)
                if path.exists() and not fresh:
                    continue  # kept from an earlier run: delete the CSV (or pass --fresh) to run it again
                controller, _, option = name.partition("+")
                base = load_config(CONTROLLERS[controller])
                duration = FEEDBACK_DURATION if base.controller.is_feedback_law else MPC_DURATION
                configs = [start_config(base, s, plant, duration, option == OPTION) for s in starts]
                began = time.perf_counter()
                rows = [row for _, row in sorted(run_map(configs, pool), key=lambda item: item[0])]
                elapsed = time.perf_counter() - began
                _write_csv(path, rows)
                times.append(f"| {name} | {plant} | {starts_name} | {len(rows)} | {elapsed:.0f} |")
                print(f"{name} {plant} {starts_name}: {elapsed:.0f} s, {_summary(rows)}", file=sys.stderr, flush=True)
    return times


def _summary(rows: list[dict]) -> str:
    c = counts(rows)
    return ", ".join(f"{k} {c[k].n}" for k in CLASSES)


def _write_csv(path: Path, rows: list[dict]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row.get(k, "")) for k in COLUMNS})
    path.write_text(buffer.getvalue())


def _cell(value: object) -> object:
    if isinstance(value, float):
        return f"{value:.6g}"
    return value


def read_csv(path: Path) -> list[dict]:
    """A map's rows, numbers parsed."""
    rows = []
    with path.open() as f:
        for row in csv.DictReader(f):
            for k in ("x", "y", "theta", "distance", "final_position_error", "final_heading_error", "path"):
                row[k] = float(row[k]) if row.get(k) not in (None, "") else math.nan
            rows.append(row)
    return rows


def report(out: Path, command: str) -> str:
    """attraction.md from the CSVs in ``out``."""
    lines = [
        "# Region of attraction",
        "",
        f"Regenerate: `{command}`. Starts: {len(grid_starts())} (x, y on a 5 x 5 grid over [-3, 3] m "
        "without the goal, times 8 headings from -pi in steps of pi/4); goal: the origin, heading 0. Converged: "
        "final position error <= 0.05 m and |heading error| <= 0.1 rad; stalled: a path under 0.01 m; other: "
        "moved but did not converge; failed: the run did not complete. NLMPC runs last "
        f"{MPC_DURATION:g} s, the feedback laws' {FEEDBACK_DURATION:g} s. fig. 7's maps also from "
        f"{len(ring_starts())} starts on rings (radii 1 and 2 m, 8 bearings from +x, times the 8 headings): "
        "`(rings)`.",
        "",
        "| map | plant | converged | stalled | other | failed |",
        "|---|---|---|---|---|---|",
    ]
    maps = [(n, "grid") for n in map_names()] + [(n, "rings") for n in RING_MAPS]
    for name, starts in maps:
        for plant in PLANTS:
            path = csv_path(out, name, plant, starts)
            if not path.exists():
                continue
            c = counts(read_csv(path))
            cells = [f"{c[k].n}/{c[k].of} [{100 * c[k].low:.0f}, {100 * c[k].high:.0f}]%" for k in CLASSES]
            label = name if starts == "grid" else f"{name} (rings)"
            lines.append(f"| {label} | {plant} | " + " | ".join(cells) + " |")
    lines += ["", "Brackets: Wilson 95% interval of the share.", ""]
    lines += _feasibility(out)
    lines += _diagnosis(out)
    return "\n".join(lines) + "\n"


def _feasibility(out: Path) -> list[str]:
    """Per NLMPC map on the kinematic plant: its stalled starts by IPOPT's status on their first problem."""
    lines = [
        "## Stalled starts: is their first problem feasible? (kinematic, IPOPT from the same warm start)",
        "",
        "| map | stalled | IPOPT's status on the first problem |",
        "|---|---|---|",
    ]
    for name in CONTROLLERS:
        path = out / f"{name}_kinematic.csv"
        base = load_config(CONTROLLERS[name])
        if base.controller.is_feedback_law or not path.exists():
            continue
        stalled = [r for r in read_csv(path) if r["class"] == "stalled"]
        statuses = Counter(
            ipopt_first_status(start_config(base, Start(r["x"], r["y"], r["theta"]), "kinematic", MPC_DURATION))
            for r in stalled
        )
        cells = ", ".join(f"{status} {n}" for status, n in statuses.most_common())
        lines.append(f"| {name} | {len(stalled)} | {cells} |")
    return [*lines, ""]


def _diagnosis(out: Path) -> list[str]:
    path = out / "fig07_exponential_kinematic.csv"
    if not path.exists():
        return []
    stalled = [r for r in read_csv(path) if r["class"] == "stalled"]
    stalled.sort(key=lambda r: (r["distance"], r["x"], r["y"], r["theta"]))
    picks = [LATERAL, *(Start(r["x"], r["y"], r["theta"]) for r in stalled[:: max(1, len(stalled) // DIAGNOSED)])]
    base = load_config(CONTROLLERS["fig07_exponential"])
    lines = [
        "## fig. 7's first sample from stalled starts (kinematic): the rings' lateral start, then grid starts",
        "",
        "J: criterion (5). Warm start: the initial input (0.1, 0.1) held. sqp: the default solver (daqp, then "
        "the qrqp retry); its J after 1 / 5 / 20 / 50 / 200 iterations is daqp's alone. pg: the largest entry of "
        "the gradient projected on the input bounds at the point returned (sqpmethod stops below 1e-6).",
        "",
        "| start [m, m, rad] | J, max abs dJ/dU at the warm start | sqp status, iterations | J after 1 / 5 / 20 / "
        "50 / 200 daqp iterations, pg after 200 | J, pg returned | u returned -> applied | "
        "IPOPT: status, iterations, J |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in picks[: DIAGNOSED + 1]:
        f = first_sample(start_config(base, s, "kinematic", MPC_DURATION))
        hist = dict(f.cost_history)
        costs = " / ".join(f"{hist.get(k, math.nan):.4f}" for k in (1, 5, 20, 50, max(hist)))
        lines.append(
            f"| ({s.x:g}, {s.y:g}, {s.theta:.3f}) | {f.guess_cost:.1f}, {f.guess_gradient:.3g} | {f.status}, "
            f"{f.iterations} | {costs}, {f.history_gradient:.2g} | "
            f"{f.cost:.4f}, {f.projected_gradient:.2g} | "
            f"({f.u_returned[0]:.3f}, {f.u_returned[1]:.3f}) -> ({f.u_applied[0]:g}, {f.u_applied[1]:g}) | "
            f"{f.ipopt_status}, {f.ipopt_iterations}, {f.ipopt_cost:.4f} |"
        )
    return lines


def figure(panels: list[tuple[str, Path]], title: str) -> bytes | None:
    """A panel per (name, CSV) of ``panels`` that exists: each start an arrow along its heading from 0.12 m off its
    position, coloured by its class."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches
    import matplotlib.pyplot as plt

    from nlmpc_mj.outputs.figure import png_bytes

    present = [(name, path) for name, path in panels if path.exists()]
    if not present:
        return None
    cols = min(5, len(present))
    rows_n = math.ceil(len(present) / cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(3.2 * cols, 3.4 * rows_n), layout="constrained", squeeze=False)
    for ax in axes.ravel()[len(present) :]:
        ax.axis("off")
    for ax, (name, path) in zip(axes.ravel(), present, strict=False):
        rows = read_csv(path)
        for cls in CLASSES:
            sel = [r for r in rows if r["class"] == cls]
            if not sel:
                continue
            th = np.array([r["theta"] for r in sel])
            x = np.array([r["x"] for r in sel]) + 0.12 * np.cos(th)
            y = np.array([r["y"] for r in sel]) + 0.12 * np.sin(th)
            ax.quiver(x, y, np.cos(th), np.sin(th), color=COLOURS[cls], scale=14, width=0.012, pivot="tail", label=cls)
        ax.plot(0, 0, "k+", ms=10)
        ax.set_xlim(-3.6, 3.6)
        ax.set_ylim(-3.6, 3.6)
        ax.set_aspect("equal")
        c = counts(rows)
        ax.set_title(f"{name.replace('+', ' + ')}\n" + " ".join(f"{k[:4]} {c[k].n}" for k in CLASSES), fontsize=7)
        ax.tick_params(labelsize=7)
    handles = [matplotlib.patches.Patch(color=COLOURS[c], label=c) for c in CLASSES]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(CLASSES), fontsize=8)
    fig.suptitle(title)
    return png_bytes(fig, dpi=60)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "attraction")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--maps", nargs="+", choices=map_names(), default=map_names())
    parser.add_argument("--plants", nargs="+", choices=PLANTS, default=list(PLANTS))
    parser.add_argument("--fresh", action="store_true", help="run every map again, even those with a CSV in --out")
    parser.add_argument("--no-report", action="store_true", help="run the maps only (no report, no figures)")
    parser.add_argument("--report-only", action="store_true", help="rebuild the report from the CSVs in --out")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    began = time.perf_counter()
    if not args.report_only:
        times = run(args.out, args.workers, args.maps, args.plants, args.fresh)
        rings = [n for n in args.maps if n in RING_MAPS]
        times += run(args.out, args.workers, rings, args.plants, args.fresh, "rings")
        table = ["| map | plant | start set | starts | wall time [s] |", "|---|---|---|---|---|", *times]
        total = f"\nTotal: {time.perf_counter() - began:.0f} s on {args.workers} workers.\n"
        with (args.out / "wall_time.md").open("a") as f:
            f.write("\n".join(table) + "\n" + total)
    if args.no_report:
        return 0
    command = "python experiments/falsification/attraction.py"
    (args.out / "attraction.md").write_text(report(args.out, command))
    heading = "class of each start (x, y [m]; arrow: heading)"
    for plant in PLANTS:
        panels = [(n, csv_path(args.out, n, plant)) for n in map_names()]
        png = figure(panels, f"Region of attraction on the {plant} plant: {heading}")
        if png is not None:
            (args.out / f"attraction_{plant}.png").write_bytes(png)
    panels = [(f"{n} ({p})", csv_path(args.out, n, p, "rings")) for n in RING_MAPS for p in PLANTS]
    png = figure(panels, f"fig. 7 from rings of 1 and 2 m: {heading}")
    if png is not None:
        (args.out / "attraction_rings.png").write_bytes(png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
