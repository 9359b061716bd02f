"""The paper-style figure of a run: states and inputs against time, and the x-y path."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from nlmpc_mj.result import Result


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """A matplotlib figure as PNG bytes; the figure is closed."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    return buffer.getvalue()


def figure_png(result: Result) -> bytes:
    """Render the figure to PNG bytes."""
    cfg = result.config
    ctrl = cfg.controller
    fig = plt.figure(figsize=(11, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=[1.3, 1])
    ax_state = fig.add_subplot(grid[0, 0])
    ax_u = fig.add_subplot(grid[1, 0], sharex=ax_state)
    ax_w = fig.add_subplot(grid[2, 0], sharex=ax_state)
    ax_xy = fig.add_subplot(grid[:, 1])

    t, poses, refs = result.times, result.poses, result.refs
    for i, (label, colour) in enumerate(zip(("x [m]", "y [m]", "theta [rad]"), ("C0", "C1", "C2"), strict=False)):
        ax_state.plot(t, poses[:, i], colour, label=label)
        ax_state.plot(t, refs[:, i], colour, ls=":", lw=1)
    ax_state.set_ylabel("state")
    ax_state.legend(loc="upper right", ncol=3, fontsize=8)
    ax_state.set_title("states (dotted: reference)", fontsize=9)

    tc = np.array(result.control.t)
    cmd = np.array(result.control.command).reshape(-1, 2)
    end = t[-1]
    for ax, col, bounds, label in ((ax_u, 0, ctrl.u_bounds, "u [m/s]"), (ax_w, 1, ctrl.w_bounds, "w [rad/s]")):
        if len(tc):
            ax.step(np.append(tc, end), np.append(cmd[:, col], cmd[-1, col]), where="post", color="C3")
        for b in bounds:
            ax.axhline(b, color="0.5", ls="--", lw=0.8)
        ax.set_ylabel(label)
    ax_w.set_xlabel("t [s]")
    fails = [tt for tt, s in zip(tc, result.control.status(), strict=False) if s.startswith("failed")]
    if fails:
        ax_u.plot(fails, np.zeros(len(fails)), "kx", ms=4, label="solver failure")
        ax_u.legend(loc="upper right", fontsize=8)

    if np.ptp(refs[:, :2], axis=0).max() < 1e-12:
        ax_xy.plot(*refs[0, :2], "k+", ms=14, mew=2, label="setpoint")
    else:
        ax_xy.plot(refs[:, 0], refs[:, 1], color="0.6", ls="--", label="reference")
    ax_xy.plot(poses[:, 0], poses[:, 1], "C0", label="path")
    ax_xy.plot(*poses[0, :2], "go", label="start")
    ax_xy.plot(*poses[-1, :2], "rs", label="end")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.legend(loc="best", fontsize=8)
    ax_xy.grid(alpha=0.3)

    m = result.metrics
    fig.suptitle(
        f"{cfg.name}: {ctrl.type}, integrated error {m['integrated_error']:.4f}, "
        f"final position error {m['final_position_error']:.2e} m",
        fontsize=10,
    )
    return png_bytes(fig, dpi=110)
