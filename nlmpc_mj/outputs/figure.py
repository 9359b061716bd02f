"""The paper-style figure of a run: states and inputs against time, and the x-y path.

On the MuJoCo plant the input plots show, beside the commanded u and w, what the chassis achieved: where the wheels
skid (a yaw-rate step beyond the grip, docs/robot_limits.md) the two part, which the commanded inputs alone hide.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from nlmpc_mj.result import Result


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """A matplotlib figure as PNG bytes; the figure is closed."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    return buffer.getvalue()


def achieved_velocities(times: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The chassis' forward speed u [m/s] and yaw rate w [rad/s] from plant-rate true poses: over each step,
    the displacement along the heading at the step's end, and the heading's change, divided by the step.

    MuJoCo integrates positions with the velocity at the step's end (semi-implicit Euler), so on the MuJoCo
    plant these are the chassis velocity of each step (what the plant's ``achieved`` computes from qvel), to
    within the chassis' pitch and roll.

    Args:
        times: Plant-rate times [s], (N + 1,).
        poses: Plant-rate poses [x, y, theta] in [m, m, rad], theta unwrapped, (N + 1, 3).

    Returns:
        The times of the steps' ends [s], (N,), and [u, w] at them, (N, 2).
    """
    dt = np.diff(times)
    step = np.diff(poses, axis=0)
    theta = poses[1:, 2]
    u = (step[:, 0] * np.cos(theta) + step[:, 1] * np.sin(theta)) / dt
    return times[1:], np.column_stack([u, step[:, 2] / dt])


def figure(result: Result) -> Figure:
    """The run's figure: states against the reference, inputs (commanded; on the MuJoCo plant also achieved)
    against their bounds, and the x-y path."""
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

    _inputs(result, ax_u, ax_w)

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
    return fig


def _inputs(result: Result, ax_u: Axes, ax_w: Axes) -> None:
    """u and w: commanded (held over each sample), achieved by the chassis on the MuJoCo plant, and the bounds."""
    ctrl = result.config.controller
    tc = np.array(result.control.t)
    cmd = np.array(result.control.command).reshape(-1, 2)
    end = result.times[-1]
    achieved: tuple[np.ndarray, np.ndarray] | None = None
    if result.config.plant.type == "mujoco" and len(result.times) > 1:
        achieved = achieved_velocities(result.times, result.poses)
    for ax, col, bounds, label in ((ax_u, 0, ctrl.u_bounds, "u [m/s]"), (ax_w, 1, ctrl.w_bounds, "w [rad/s]")):
        if len(tc):
            held = np.append(cmd[:, col], cmd[-1, col])
            ax.step(np.append(tc, end), held, where="post", color="C3", label="commanded")
        if achieved is not None:
            ax.plot(achieved[0], achieved[1][:, col], color="C0", lw=0.9, label="achieved (chassis)")
        for k, b in enumerate(bounds):
            ax.axhline(b, color="0.5", ls="--", lw=0.8, label="bounds" if k == 0 else None)
        ax.set_ylabel(label)
    ax_w.set_xlabel("t [s]")
    fails = [tt for tt, s in zip(tc, result.control.status(), strict=False) if s.startswith("failed")]
    if fails:
        ax_u.plot(fails, np.zeros(len(fails)), "kx", ms=4, label="solver failure")
    if achieved is not None or fails:
        for ax in (ax_u, ax_w):
            ax.legend(loc="upper right", fontsize=8, ncol=4)


def figure_png(result: Result) -> bytes:
    """Render the figure to PNG bytes."""
    return png_bytes(figure(result), dpi=110)
