"""Reproducing the paper: run every paper experiment and set each claim beside what we measured."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from nlmpc_mj.config.experiments import list_experiments
from nlmpc_mj.config.load import load_config
from nlmpc_mj.loop import run_experiment
from nlmpc_mj.metrics import SETTLE_HEADING, SETTLE_POSITION, tracking_time
from nlmpc_mj.result import Result

PAPER_SAMSON = 1.94
PAPER_ASTOLFI = 0.28
BASELINE_RTOL = 0.05
"""Relative tolerance within which an integrated error counts as the paper's value."""
TRACKING_TOLERANCE = 0.01
"""Position error in [m] within which the circle counts as tracked."""


@dataclass(frozen=True)
class Claim:
    """One row of reproduction.md."""

    figure: str
    claim: str
    measured: str
    reproduced: bool


def run_paper(overrides: list[str] | None = None) -> dict[str, Result]:
    """Run every experiment in experiments/paper, by stem."""
    found = {n.split("/", 1)[1]: p for n, p in list_experiments().items() if n.startswith("paper/")}
    return {name: run_experiment(load_config(path, overrides)) for name, path in found.items()}


def _offset(r: Result) -> float:
    return float(r.metrics["final_position_error"])


def _settled(r: Result) -> bool:
    return r.metrics["settling_time"] is not None


def _track(r: Result) -> float | None:
    return tracking_time(r.times, r.poses, r.refs, TRACKING_TOLERANCE)


def _fmt(value: float | None, unit: str = "s") -> str:
    return "never" if value is None else f"{value:.2f} {unit}"


def evaluate_claims(runs: dict[str, Result]) -> list[Claim]:
    """Judge each claim of the paper from the runs (keys: experiment stems)."""
    f = runs
    claims: list[Claim] = []
    add: Callable[[str, str, str, bool], None] = lambda *a: claims.append(Claim(*a))  # noqa: E731
    f5, f6, f7, f8, f9 = (
        f[k]
        for k in (
            "fig05_constant",
            "fig06_terminal_weight",
            "fig07_exponential",
            "fig08_terminal_constraint",
            "fig09_exponential_terminal_constraint",
        )
    )
    y5 = f5.metrics["final_state"][1]
    add(
        "5",
        "constant weighting leaves a steady offset in y",
        f"final y = {y5:.4f} m, final x = {f5.metrics['final_state'][0]:.1e} m, theta = "
        f"{f5.metrics['final_state'][2]:.1e} rad",
        abs(y5) > SETTLE_POSITION and not _settled(f5),
    )
    add(
        "6",
        "a terminal weight of 100 gives a smaller offset, still not zero",
        f"final position error {_offset(f6):.4f} m vs {_offset(f5):.4f} m (fig 5)",
        SETTLE_POSITION < _offset(f6) < _offset(f5),
    )
    umax = f7.metrics["max_abs_input"]
    add(
        "7",
        "exponential weights (factor 2): no offset",
        f"final position error {_offset(f7):.1e} m, settled (0.01 m, 0.02 rad) at {_fmt(f7.metrics['settling_time'])}",
        _settled(f7),
    )
    add(
        "7",
        "the inputs reach their bounds and do not violate them",
        f"max |u| = {umax[0]:.3f} (bound 2), max |w| = {umax[1]:.3f} (bound 3), "
        f"{f7.metrics['input_bound_violations']} violations",
        f7.metrics["input_bound_violations"] == 0 and (umax[0] >= 2 - 1e-3 or umax[1] >= 3 - 1e-3),
    )
    for name, r in (("8", f8), ("9", f9)):
        add(
            name,
            "the terminal constraint makes the response offset-free",
            f"final position error {_offset(r):.1e} m, settled at {_fmt(r.metrics['settling_time'])}",
            _settled(r),
        )
    s7, s8, s9 = (r.metrics["settling_time"] for r in (f7, f8, f9))
    add(
        "8",
        "constant weights with terminal constraint: not faster than exponential weighting",
        f"settled at {_fmt(s8)} vs {_fmt(s7)} (fig 7)",
        _slower_or_equal(s8, s7),
    )
    add(
        "9",
        "terminal constraint with exponential weights: not faster than exponential weighting only",
        f"settled at {_fmt(s9)} vs {_fmt(s7)} (fig 7); integrated error {f9.metrics['integrated_error']:.4f} "
        f"vs {f7.metrics['integrated_error']:.4f}",
        _slower_or_equal(s9, s7),
    )
    lin, nl = f["fig10_tracking_linearised"], f["fig10_tracking_nonlinear"]
    tl, tn = _track(lin), _track(nl)
    add(
        "10",
        "nonlinear optimisation tracks the circle faster than the linearised MPC",
        f"integrated error {nl.metrics['integrated_error']:.4f} (nonlinear) vs {lin.metrics['integrated_error']:.4f} "
        f"(linearised); within {TRACKING_TOLERANCE} m from {_fmt(tn)} vs {_fmt(tl)}",
        nl.metrics["integrated_error"] < lin.metrics["integrated_error"] and _slower_or_equal(tl, tn),
    )
    ex, tc = f["fig11_tracking_exponential"], f["fig11_tracking_terminal_constraint"]
    te, tt = _track(ex), _track(tc)
    add(
        "11",
        "exponential weights track the circle after about 1 s",
        f"within {TRACKING_TOLERANCE} m from {_fmt(te)}",
        te is not None and te <= 2.0,
    )
    add(
        "11",
        "the terminal constraint tracks more slowly",
        f"within {TRACKING_TOLERANCE} m from {_fmt(tt)} vs {_fmt(te)}",
        _slower_or_equal(tt, te) and tt != te,
    )
    for key, what in (
        ("linearised_tracking_exponential", "exponential weights"),
        ("linearised_tracking_terminal_constraint", "a terminal constraint"),
    ):
        r = f[key]
        reasons = Counter(s.removeprefix("failed:") for s in r.control.status() if s.startswith("failed:"))
        why = "; ".join(f"{n} x {reason}" for reason, n in reasons.most_common(2)) or "no QP failed"
        add(
            "sec 4.2",
            f"the linearised MPC does not succeed with {what}",
            f"{r.metrics['solver_failures']} of {r.metrics['steps']} QPs failed ({why}); final position error "
            f"{_offset(r):.3f} m, integrated error {r.metrics['integrated_error']:.3g}",
            r.metrics["solver_failures"] > 0 or _offset(r) > 5 * SETTLE_POSITION,
        )
    sam, ast = f["fig03_samson"].metrics["integrated_error"], f["fig04_astolfi"].metrics["integrated_error"]
    add(
        "3",
        f"Samson: integrated error over 10 s from [2, -1, 1] is {PAPER_SAMSON}",
        f"{sam:.3f} ({100 * (sam / PAPER_SAMSON - 1):+.1f}%)",
        abs(sam / PAPER_SAMSON - 1) <= BASELINE_RTOL,
    )
    ast_peak = f["fig04_astolfi"].metrics["max_abs_input"]
    add(
        "4",
        f"Astolfi: integrated error over 10 s from [2, -1, 1] is {PAPER_ASTOLFI}",
        f"{ast:.3f} ({100 * (ast / PAPER_ASTOLFI - 1):+.1f}%), peak |u| = {ast_peak[0]:.1f} m/s, "
        f"|w| = {ast_peak[1]:.1f} rad/s",
        abs(ast / PAPER_ASTOLFI - 1) <= BASELINE_RTOL,
    )
    mpc = f["nlmpc_from_2_-1_1"].metrics["integrated_error"]
    add(
        "3-4",
        "NLMPC from the same initial state has a lower integrated error than both",
        f"{mpc:.3f} with |u| <= 2, |w| <= 3 (Samson {sam:.3f}, Astolfi {ast:.3f})",
        mpc < min(sam, ast),
    )
    wide = f["nlmpc_from_2_-1_1_wide_bounds"].metrics
    add(
        "3-4 (ours)",
        "with input bounds covering Astolfi's peak inputs, NLMPC's integrated error is below both",
        f"{wide['integrated_error']:.3f} with |u| <= 12, |w| <= 18; peak |u| = {wide['max_abs_input'][0]:.1f}, "
        f"|w| = {wide['max_abs_input'][1]:.1f}",
        wide["integrated_error"] < min(sam, ast),
    )
    return claims


def _slower_or_equal(a: float | None, b: float | None) -> bool:
    """Whether time ``a`` is not earlier than time ``b`` (None = never, the slowest)."""
    if a is None:
        return True
    return b is not None and a >= b


def reproduction_markdown(claims: list[Claim], command: str) -> str:
    """reproduction.md: the claims table."""
    lines = [
        "# Reproduction of van Essen and Nijmeijer, NLMPC of constrained mobile robots",
        "",
        f"Produced by `{command}` on the exact kinematic unicycle. Thresholds: settled = position error "
        f"<= {SETTLE_POSITION} m and heading error <= {SETTLE_HEADING} rad to the end; tracked = position "
        f"error <= {TRACKING_TOLERANCE} m to the end; baseline values within {BASELINE_RTOL:.0%}.",
        "",
        "| fig | paper's claim | measured | outcome |",
        "|---|---|---|---|",
    ]
    for c in claims:
        cells = [c.figure, c.claim, c.measured, "reproduced" if c.reproduced else "differs"]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    n = sum(c.reproduced for c in claims)
    lines += ["", f"{n} of {len(claims)} claims reproduced.", ""]
    return "\n".join(lines)


def reproduce(out_dir: Path, overrides: list[str] | None = None, write_runs: bool = True) -> list[Claim]:
    """Run the paper, write each run's outputs and reproduction.md into ``out_dir``."""
    from nlmpc_mj.outputs.files import write_atomic, write_outputs

    runs = run_paper(overrides)
    if write_runs:
        for name, result in runs.items():
            write_outputs(result, Path(out_dir) / name)
    claims = evaluate_claims(runs)
    write_atomic(Path(out_dir) / "reproduction.md", reproduction_markdown(claims, "nlmpc-mj reproduce").encode())
    return claims
