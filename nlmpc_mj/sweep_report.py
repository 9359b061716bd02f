"""Summaries and figures of a sweep's results: success rates, error statistics, CVaR, plots."""

from __future__ import annotations

import io
from collections import defaultdict
from typing import Any

import numpy as np

from nlmpc_mj.sweep_config import Sweep, linked


def cvar(values: np.ndarray, alpha: float = 0.9) -> float:
    """Conditional value at risk: the mean of the worst (1 - alpha) fraction (at least one value)."""
    values = np.sort(np.asarray(values, dtype=float))
    if not len(values):
        return float("nan")
    k = max(1, int(np.ceil((1 - alpha) * len(values))))
    return float(values[-k:].mean())


def group_stats(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The statistics of one (controller, level) group."""
    ie = np.array([r["integrated_error"] for r in rows if isinstance(r.get("integrated_error"), int | float)])
    fe = np.array([r["final_position_error"] for r in rows if isinstance(r.get("final_position_error"), int | float)])
    solved = [r for r in rows if isinstance(r.get("steps"), int) and r["steps"] > 0]
    fails = sum(r["solver_failures"] for r in solved if isinstance(r.get("solver_failures"), int))
    steps = sum(r["steps"] for r in solved)
    return {
        "trials": len(rows),
        "success": sum(1 for r in rows if r.get("passed") is True) / len(rows) if rows else float("nan"),
        "ie_median": float(np.median(ie)) if len(ie) else float("nan"),
        "ie_p90": float(np.percentile(ie, 90)) if len(ie) else float("nan"),
        "ie_cvar90": cvar(ie),
        "final_median": float(np.median(fe)) if len(fe) else float("nan"),
        "solver_failure_rate": fails / steps if steps else float("nan"),
        "errors": sum(1 for r in rows if r.get("status") == "error"),
    }


def summarise(rows: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, float]]:
    """Statistics per (controller, level), in first-seen order."""
    groups: dict[tuple[str, str], list] = defaultdict(list)
    for r in sorted(rows, key=lambda r: r["index"]):
        groups[(str(r["controller"]), str(r["level"]))].append(r)
    return {k: group_stats(v) for k, v in groups.items()}


def summary_markdown(sweep: Sweep, rows: list[dict[str, Any]], command: str) -> str:
    """summary.md: one table row per controller and mismatch level."""
    lines = [
        f"# Sweep {sweep.name}",
        "",
        f"Produced by `{command}`: {len(rows)} trials, base `{sweep.base.name}`, seed {sweep.seed}. "
        "A trial passes if it completes (no tipping, no physics failure) with final position error "
        f"<= {sweep.criterion.final_position_error} m. "
        "IE is the integrated error (1/T) int |x - r|^2 dt; CVaR(0.9) is the mean of its worst 10%; solver-failure "
        "rate is failed solves per solve.",
        "",
        "| controller | mismatch | trials | success | IE median | IE p90 | IE CVaR(0.9) | final error median [m] | "
        "solver-failure rate |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (controller, level), s in summarise(rows).items():
        lines.append(
            f"| {controller} | {level} | {s['trials']} | {s['success']:.0%} | {_g(s['ie_median'])} | "
            f"{_g(s['ie_p90'])} | {_g(s['ie_cvar90'])} | {_g(s['final_median'])} | {_g(s['solver_failure_rate'])} |"
        )
    errors = [r for r in rows if r.get("status") == "error"]
    if errors:
        lines += ["", f"{len(errors)} trials raised; first: `{errors[0].get('error')}`."]
    return "\n".join(lines) + "\n"


def _g(value: float) -> str:
    return "n/a" if value != value else f"{value:.3g}"


def figures(sweep: Sweep, rows: list[dict[str, Any]]) -> dict[str, bytes]:
    """PNG figures: metric against each grid key (a line per controller), or heat maps for 2-D grids."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out: dict[str, bytes] = {}
    keys = [linked(k)[0] for k in sweep.grid]
    grid_rows = [r for r in rows if r["level"] != "montecarlo"]
    if not grid_rows or not keys:
        return out
    if len(keys) == 1:
        key = keys[0]
        fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
        for controller in sweep.controllers:
            mine = sorted((r for r in grid_rows if r["controller"] == controller), key=lambda r: _num(r[key]))
            xs = [_num(r[key]) for r in mine]
            axes[0].plot(xs, [1.0 if r.get("passed") else 0.0 for r in mine], "o-", label=controller)
            axes[1].semilogy(xs, [max(_num(r.get("integrated_error")), 1e-6) for r in mine], "o-", label=controller)
        axes[0].set_ylabel("passed (1) / failed (0)")
        axes[1].set_ylabel("integrated error")
        for ax in axes:
            ax.set_xlabel(key)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{sweep.name}: {key}")
        out[f"{key.rsplit('.', 1)[-1]}.png"] = _png(fig)
    elif len(keys) == 2 and all(np.isfinite(_num(r[k])) for r in grid_rows for k in keys):
        a, b = keys
        xs = sorted({_num(r[a]) for r in grid_rows})
        ys = sorted({_num(r[b]) for r in grid_rows})
        fig, axes = plt.subplots(
            1, len(sweep.controllers), figsize=(4 * len(sweep.controllers), 3.6), squeeze=False, layout="constrained"
        )
        for ax, controller in zip(axes[0], sweep.controllers, strict=True):
            img = np.full((len(ys), len(xs)), np.nan)
            for r in grid_rows:
                if r["controller"] == controller:
                    img[ys.index(_num(r[b])), xs.index(_num(r[a]))] = np.log10(
                        max(_num(r.get("integrated_error")), 1e-6)
                    )
            im = ax.imshow(img, origin="lower", aspect="auto", extent=[xs[0], xs[-1], ys[0], ys[-1]], cmap="viridis")
            ax.set_title(controller, fontsize=9)
            ax.set_xlabel(a.rsplit(".", 1)[-1])
            ax.set_ylabel(b.rsplit(".", 1)[-1])
        fig.colorbar(im, ax=axes[0].tolist(), label="log10 integrated error")
        out["heatmap.png"] = _png(fig)
    return out


def _num(value: Any) -> float:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else float("nan")


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return buffer.getvalue()
