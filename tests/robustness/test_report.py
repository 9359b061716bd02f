"""Sweep reports: summary statistics (success with Wilson intervals, medians, CVaR, spread), paired
comparisons, and the figures."""

import csv
import math
import statistics

import numpy as np
import pytest
from pngs import colour_pixels, decode, ink
from sweeps import SWEEP, Inline, run

from nlmpc_mj.robustness.report import cvar, figures, paired_comparisons, spread_flag, summarise, summary_markdown
from nlmpc_mj.robustness.runner import read_results
from nlmpc_mj.robustness.spec import load_sweep


def test_cvar_and_group_statistics():
    assert cvar(np.arange(1.0, 11.0)) == 10.0  # worst 10% of 10 values: the largest
    assert cvar(np.arange(1.0, 101.0)) == pytest.approx(95.5)  # mean of 91..100
    rows = [
        {
            "index": i,
            "controller": "c",
            "level": "l",
            "passed": i < 3,
            "integrated_error": float(i),
            "final_position_error": 0.01 * i,
            "solver_failures": 1,
            "steps": 10,
            "status": "completed",
        }
        for i in range(4)
    ]
    s = summarise(rows)[("c", "l")]
    assert s["success"] == 0.75 and s["ie_median"] == 1.5 and s["solver_failure_rate"] == pytest.approx(0.1)
    # Wilson 95% interval of 3 of 4, by hand: (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)
    z, n, p = 1.959963984540054, 4, 0.75
    centre, half = p + z * z / (2 * n), z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert s["success_ci"] == pytest.approx(((centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)))
    assert s["ie_ci"][0] <= 1.5 <= s["ie_ci"][1] and s["ie_ci"][0] >= 0.0 and s["ie_ci"][1] <= 3.0
    assert s["ie_cv"] == pytest.approx(np.std([0, 1, 2, 3], ddof=1) / 1.5)
    assert spread_flag(s) == "mixed, chaotic"


def test_paired_comparisons_pair_by_seed_and_count_discordant_draws():
    rows = [
        {"index": i, "controller": c, "level": "montecarlo", "seed": seed, "passed": passed}
        for i, (c, seed, passed) in enumerate(
            [("a", 1, True), ("b", 1, False), ("a", 2, True), ("b", 2, False), ("a", 3, True), ("b", 3, True)]
        )
    ]
    (c,) = paired_comparisons(rows)
    assert (c.a, c.b, c.pairs, c.a_only, c.b_only) == ("a", "b", 3, 2, 0)
    assert c.difference == pytest.approx(2 / 3) and c.p_value == pytest.approx(0.5)  # 2 * 0.5^2


Z = 1.959963984540054
"""The standard normal's 97.5% quantile."""


def wilson_by_hand(k: int, n: int) -> tuple[float, float]:
    """(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)."""
    p = k / n
    centre, half = p + Z * Z / (2 * n), Z * math.sqrt(p * (1 - p) / n + Z * Z / (4 * n * n))
    return (centre - half) / (1 + Z * Z / n), (centre + half) / (1 + Z * Z / n)


def mcnemar_by_hand(a_only: int, b_only: int) -> float:
    """Two-sided exact binomial p-value of min(a_only, b_only) of a_only + b_only at 1/2."""
    n = a_only + b_only
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, k) for k in range(min(a_only, b_only) + 1)) / 2**n)


def table(markdown: str, header: str) -> list[list[str]]:
    """The cells of each row of the table whose header row starts with ``header``."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def interval(cell: str) -> tuple[float, float]:
    lo, hi = cell.strip("[]").split(",")
    return float(lo), float(hi)


@pytest.fixture(scope="module")
def replicated(tmp_path_factory):
    """The small sweep with 3 replicates (24 trials, some failing) run in this process: (sweep, results.csv)."""
    folder = tmp_path_factory.mktemp("replicated")
    path = folder / "small.toml"
    path.write_text(SWEEP.replace("seed = 3", "seed = 3\nreplicates = 3"))
    sweep = load_sweep(path)
    run(sweep, Inline(), folder / "results.csv")
    return sweep, folder / "results.csv"


def test_summary_md_states_the_statistics_of_results_csv(replicated):
    """Every cell of summary.md against the same statistics computed here from results.csv's text."""
    sweep, results = replicated
    rows = read_results(results)
    summary = summary_markdown(sweep, rows, "test")
    with results.open(newline="") as handle:
        raw = sorted(csv.DictReader(handle), key=lambda r: int(r["index"]))
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    for r in raw:
        groups.setdefault((r["controller"], r["level"]), []).append(r)
    cells = table(summary, "| controller | mismatch |")
    assert [(c[0], c[1]) for c in cells] == list(groups)  # one row per group, in first-seen order
    assert len(raw) == 24 and "24 trials" in summary
    mixed = 0
    for c, ((_, level), group) in zip(cells, groups.items(), strict=True):
        n = len(group)
        passed = sum(r["passed"] == "True" for r in group)
        ie = sorted(float(r["integrated_error"]) for r in group)
        pos = [float(r["integrated_position_error"]) for r in group]
        final = [float(r["final_position_error"]) for r in group]
        assert int(c[2]) == n == (3 if level != "montecarlo" else 6)
        assert c[3] == f"{round(100 * passed / n)}%"
        lo, hi = interval(c[4])
        expected_lo, expected_hi = wilson_by_hand(passed, n)
        assert lo == pytest.approx(expected_lo, abs=0.005) and hi == pytest.approx(expected_hi, abs=0.005)
        for median_cell, ci_cell, values in ((c[5], c[6], ie), (c[7], c[8], pos), (c[9], c[10], final)):
            median = statistics.median(values)
            assert float(median_cell) == pytest.approx(median, rel=5e-3)  # printed to 3 significant digits
            ci_lo, ci_hi = interval(ci_cell)  # a percentile bootstrap of the median stays inside the data
            assert min(values) * (1 - 5e-3) <= ci_lo <= median * (1 + 5e-3)
            assert median * (1 - 5e-3) <= ci_hi <= max(values) * (1 + 5e-3)
        worst = ie[-math.ceil(0.1 * n) :]  # CVaR(0.9): the mean of the worst 10%, at least one value
        assert float(c[11]) == pytest.approx(sum(worst) / len(worst), rel=5e-3)
        cv = statistics.stdev(ie) / statistics.mean(ie)
        assert float(c[12]) == pytest.approx(cv, rel=5e-3)
        flags = (["mixed"] if 0 < passed < n else []) + (["chaotic"] if cv > 0.5 else [])
        assert c[13] == ", ".join(flags)
        failures = sum(int(r["solver_failures"]) for r in group) / sum(int(r["steps"]) for r in group)
        assert float(c[14]) == pytest.approx(failures, abs=1e-12)
        mixed += 0 < passed < n
    assert mixed >= 1  # the sweep has a group whose replicates disagree: the Wilson interval is not trivial


def test_summary_md_pairs_the_controllers_on_the_same_draws(replicated):
    """exp against const on the 6 Monte Carlo draws (2 draws x 3 replicates), paired by seed."""
    sweep, results = replicated
    rows = read_results(results)
    with results.open(newline="") as handle:
        draws = [r for r in csv.DictReader(handle) if r["level"] == "montecarlo"]
    (c,) = table(summary_markdown(sweep, rows, "test"), "| a | b |")
    a, b = c[0], c[1]
    assert {a, b} == {"exp", "const"} and c[2] == "6"
    by = {k: {r["seed"]: r["passed"] == "True" for r in draws if r["controller"] == k} for k in (a, b)}
    assert by[a].keys() == by[b].keys() and len(by[a]) == 6
    a_only = sum(by[a][s] and not by[b][s] for s in by[a])
    b_only = sum(by[b][s] and not by[a][s] for s in by[a])
    rate_a, rate_b = (sum(by[k].values()) / 6 for k in (a, b))
    assert c[3] == f"{round(100 * rate_a)}%" and c[4] == f"{round(100 * rate_b)}%"
    assert float(c[5]) == pytest.approx(rate_a - rate_b, abs=5e-4)
    lo, hi = interval(c[6])
    assert -1.0 <= lo <= rate_a - rate_b + 5e-4 and rate_a - rate_b - 5e-4 <= hi <= 1.0
    assert (int(c[7]), int(c[8])) == (a_only, b_only) and a_only + b_only > 0
    assert float(c[9]) == pytest.approx(mcnemar_by_hand(a_only, b_only), rel=1e-3)


def test_the_grid_figure_plots_each_controller_at_100_dpi(replicated):
    """One key swept: sensor_noise_std.png, 11 x 4.2 in at 100 dpi, one line per controller in its colour."""
    sweep, results = replicated
    pngs = figures(sweep, read_results(results))
    assert set(pngs) == {"sensor_noise_std.png"}
    image = decode(pngs["sensor_noise_std.png"])
    assert image.shape[:2] == (420, 1100)
    assert 0.01 < ink(image) < 0.5  # axes, lines and labels on a white page
    for colour in ("#1f77b4", "#ff7f0e"):  # matplotlib's C0 and C1: exp and const
        assert colour_pixels(image, colour) > 200


def test_a_two_key_grid_gives_a_heat_map_per_controller(tmp_path):
    """Two numeric grid keys: heatmap.png, a panel per controller (4 x 3.6 in each at 100 dpi), each cell
    coloured by its log median IE on the panel's own scale, so each panel spans viridis end to end."""
    grid = '[grid]\n"plant.mismatch.measurement_delay" = [0.0, 0.05]\n"plant.mismatch.computation_delay" = [0.0, 0.1]\n'
    path = tmp_path / "two.toml"
    path.write_text(SWEEP.split("[grid]")[0] + grid)
    sweep = load_sweep(path)
    rows = run(sweep, Inline(), tmp_path / "r.csv")
    assert len(rows) == 2 * 4 and len({r["integrated_error"] for r in rows}) == 8
    pngs = figures(sweep, rows)
    assert set(pngs) == {"heatmap.png"}
    image = decode(pngs["heatmap.png"])
    assert image.shape[:2] == (360, 800)
    for colour in ("#440154", "#fde725"):  # viridis at 0 and 1: the lowest and highest cell of each panel
        assert colour_pixels(image, colour, tol=0.03) > 2 * 5000  # two panels, each cell about 150 x 130 px


def test_the_summary_does_not_depend_on_the_order_of_the_rows(replicated):
    """results.csv is written in completion order (workers, a cluster, a resume); the summary must not be."""
    sweep, results = replicated
    rows = sorted(read_results(results), key=lambda r: r["index"])
    assert summary_markdown(sweep, rows, "test") == summary_markdown(sweep, rows[::-1], "test")


def test_summary_md_ends_with_its_provenance(replicated):
    """The last section names the versions, the git commit (where there is one), Python and the platform of
    the process that wrote it."""
    import importlib.metadata
    import platform

    from nlmpc_mj.provenance import provenance

    sweep, results = replicated
    summary = summary_markdown(sweep, read_results(results), "test")
    section = summary.split("\n## Provenance\n", 1)[1]
    assert "\n## " not in section  # the last section
    for dist in ("nlmpc-mj", "mujoco", "casadi", "numpy", "rerun-sdk"):
        assert f"{dist} {importlib.metadata.version(dist)}" in section
    p = provenance()
    assert (f"git commit `{p['git_commit']}`" if p["git_commit"] else "no git checkout") in section
    assert f"Python {platform.python_version()}" in section and f"`{platform.platform()}`" in section


def test_the_summary_gives_each_requirements_satisfaction_and_median_robustness_with_their_intervals(tmp_path):
    from nlmpc_mj.robustness.stats import bootstrap_interval, wilson_interval

    path = tmp_path / "r.toml"
    path.write_text(SWEEP + '[requirements]\nsettle = "always[1,2](position_error < 0.5)"\n')
    sweep = load_sweep(path)
    values = [0.1, -0.2, 0.3, 0.05, -0.01]
    rows = [
        {"index": i, "controller": "exp", "level": "montecarlo", "seed": i, "status": "completed",
         "passed": v >= 0, "robustness.settle": v}
        for i, v in enumerate(values)
    ]  # fmt: skip
    rows.append({"index": 5, "controller": "exp", "level": "montecarlo", "seed": 5, "status": "error", "passed": False})
    text = summary_markdown(sweep, rows, "nlmpc-mj sweep r.toml")
    assert "satisfies `settle`" in text and "| settle | `always[1,2](position_error < 0.5)` |" in text
    lo, hi = wilson_interval(3, 5)
    blo, bhi = bootstrap_interval(values)
    line = next(x for x in text.splitlines() if x.startswith("| exp | montecarlo | settle |"))
    assert line == f"| exp | montecarlo | settle | 5 | 60% | [{lo:.2f}, {hi:.2f}] | 0.05 | [{blo:.3g}, {bhi:.3g}] |"
    # a sweep with the rule alone has no such section: its success column is the rule's satisfaction
    assert "## Requirements" not in summary_markdown(load_sweep(_write(tmp_path, SWEEP)), rows, "x")


def _write(tmp_path, text):
    path = tmp_path / "plain.toml"
    path.write_text(text)
    return path
