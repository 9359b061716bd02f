"""Robustness margins: bisection to the resolution, pass rates over replicates, and the margin command."""

import pytest
from paths import PAPER
from pngs import colour_pixels, decode
from sweeps import Inline, margin_sweep

from nlmpc_mj.robustness.margin import Evaluation, Search, run_margins
from nlmpc_mj.robustness.spec import MarginSpec, load_sweep, margin_replicates


@pytest.mark.parametrize(
    ("threshold", "expected", "beyond", "nominal_fails"),
    [(1.37, 0.37, False, False), (5.0, 1.0, True, False), (0.5, 0.0, False, True)],
)
def test_bisection_finds_the_margin_within_its_resolution(threshold, expected, beyond, nominal_fails):
    """Values below a threshold pass: the search must bracket it to the resolution."""
    search = Search("c", "k", "+", MarginSpec(1.0, 0.0, 2.0, 0.01), 0.9)
    while (value := search.next_value()) is not None:
        search.record(Evaluation(value, 10 if value < threshold else 0, 10))
    found = search.result
    assert found.beyond_range is beyond and found.fails_at_nominal is nominal_fails
    assert found.margin <= expected + 1e-12 and found.margin >= expected - 0.01
    if not beyond and not nominal_fails:
        assert found.good.value < threshold <= found.bad.value and found.bad.value - found.good.value <= 0.01


def test_a_margin_value_passes_only_at_the_pass_rate_of_its_replicates():
    """9 of 10 replicates pass below 1.5, 8 of 10 from there to 1.8, none beyond: at pass_rate 0.9 the margin
    stops at 1.5, at 0.8 at 1.8."""

    def passed(value):
        return 9 if value < 1.5 else 8 if value < 1.8 else 0

    for rate, edge in ((0.9, 1.5), (0.8, 1.8)):
        search = Search("c", "k", "+", MarginSpec(1.0, 0.0, 3.0, 0.001), rate)
        while (value := search.next_value()) is not None:
            search.record(Evaluation(value, passed(value), 10))
        assert search.result.good.value < edge <= search.result.bad.value
        assert search.result.good.passed == passed(search.result.good.value)


def test_margins_run_every_replicate_with_its_own_seed_on_the_pool(tmp_path):
    sweep = load_sweep(margin_sweep(tmp_path, replicates=3, pass_rate=0.6, high=0.3, resolution=0.05))
    calls = []

    def fake(base, config, trial, bound, rrd):
        calls.append((trial["controller"], trial["seed"], config))
        value = config.plant.mismatch.measurement_delay
        return {"passed": value < 0.1 * (1 + trial["replicate"]), "final_position_error": 0.0}

    import nlmpc_mj.robustness.margin as margin_module

    original = margin_module.run_trial
    margin_module.run_trial = fake
    try:
        found = run_margins(sweep, Inline())
    finally:
        margin_module.run_trial = original
    assert len(found) == 2 and all(m.direction == "+" for m in found)
    for m in found:  # 2 of 3 replicates pass below 0.2: at pass_rate 0.6 the margin is 0.2 (resolution 0.05)
        assert m.good.value < 0.2 <= m.bad.value and m.bad.value - m.good.value <= 0.05
        assert (m.good.passed, m.bad.passed) == (2, 1)
        assert m.trials == 3 * m.evaluations
    seeds = {s for _, s, _ in calls}
    assert len(seeds) == 3  # one seed per replicate, the same for every value and controller
    assert all(config.initial_state != sweep.initial_state for _, _, config in calls)  # perturbed per replicate
    assert all(config.seed == seed for _, seed, config in calls)


def test_cli_margin_writes_brackets_with_their_replicates(tmp_path):
    """Measurement delay on fig. 7 (2 s, kinematic): the NLMPC passes at nominal and fails at 0.5 s."""
    import json
    import subprocess
    import sys

    path = margin_sweep(tmp_path, replicates=2, pass_rate=0.5, high=0.5, resolution=0.1)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "nlmpc_mj.cli", "margin", str(path), "--out", str(out), "--workers", "2"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    found = json.loads((out / "margins.json").read_text())
    exp = next(m for m in found if m["controller"] == "exp")
    assert exp["trials"] == 2 * exp["evaluations"] == 2 * len(exp["history"])
    assert exp["good"]["passed"] >= 1 and exp["bad"]["passed"] <= 0 and exp["bad"]["value"] <= 0.5
    assert 0 < exp["bad"]["value"] - exp["good"]["value"] <= 0.1
    table = (out / "margins.md").read_text()
    assert f"passes {exp['good']['passed']}/2 at" in table
    # The bracket against direct runs of the same replicates at its two values, and the bisection's values.
    sweep = load_sweep(path)
    for m in found:
        values = [e["value"] for e in m["history"]]
        assert values[0] == 0.0  # nominal first
        if m["fails_at_nominal"]:
            assert m["margin"] == 0.0 and m["history"][0]["passed"] == direct_passes(sweep, m["controller"], 0.0) == 0
            continue
        assert values[1] == 0.5  # then the range end, then halving the bracket
        good, bad = 0.0, 0.5
        for e in m["history"][2:]:
            assert e["value"] == pytest.approx((good + bad) / 2, abs=1e-12)
            good, bad = (e["value"], bad) if e["passed"] >= 1 else (good, e["value"])
        assert (m["good"]["value"], m["bad"]["value"]) == pytest.approx((good, bad)) and m["margin"] == m["good"][
            "value"
        ]
        for end in ("good", "bad"):
            assert m[end]["passed"] == direct_passes(sweep, m["controller"], m[end]["value"])
    assert not exp["fails_at_nominal"]
    image = decode((out / "margins.png").read_bytes())
    assert image.shape[:2] == (270, 1000)  # 10 x (0.6 x 1 key x 2 controllers + 1.5) in at 100 dpi
    assert colour_pixels(image, "#1f77b4") > 500  # exp's bar (C0), about a fifth of the half-width


def direct_passes(sweep, controller: str, value: float) -> int:
    """Replicates of a margin evaluation that pass, run here one by one from the sweep's own settings."""
    from nlmpc_mj import load_config, run_experiment

    overrides = {"exp": [], "const": ["controller.weight_growth=1.0"]}[controller]
    passed = 0
    for seed, perturbation in margin_replicates(sweep):
        state = perturbation["initial_state"]
        cfg = load_config(
            PAPER / "fig07_exponential.toml",
            [
                "duration=2.0",
                *overrides,
                f"plant.mismatch.measurement_delay={value!r}",
                f"initial_state={state}",
                f"seed={seed}",
            ],
        )
        metrics = run_experiment(cfg).metrics
        passed += metrics["status"] == "completed" and metrics["final_position_error"] <= 0.05
    return passed


def test_a_margin_searches_where_a_requirement_fails_and_brackets_the_grids_boundary(tmp_path):
    """The measurement delay at which 'settle' fails, by bisection, lies between the grid values of a sweep of
    the same key (another path through the runner) that satisfy and break it."""
    from nlmpc_mj.robustness.runner import read_results, run_sweep
    from nlmpc_mj.robustness.spec import trials

    common = (
        'base = "paper/fig07_exponential"\nseed = 1\nset = { duration = 6.0 }\n'
        '[requirements]\nsettle = "always[5,6](position_error < 0.02)"\n'
    )
    margin = tmp_path / "m.toml"
    margin.write_text(
        common + '[margin]\npass_rate = 1.0\n"plant.mismatch.measurement_delay" = '
        "{ nominal = 0.0, low = 0.0, high = 0.4, resolution = 0.02 }\n"
    )
    found = [m for m in run_margins(load_sweep(margin), Inline()) if m.direction == "+"][0]
    assert not found.beyond_range and not found.fails_at_nominal
    grid = tmp_path / "g.toml"
    values = [round(0.02 * k, 2) for k in range(21)]
    grid.write_text(common + f'[grid]\n"plant.mismatch.measurement_delay" = {values}\n')
    sweep = load_sweep(grid)
    run_sweep(sweep, trials(sweep), Inline(), tmp_path / "g.csv", "none")
    held = {r["plant.mismatch.measurement_delay"]: r["robustness.settle"] >= 0 for r in read_results(tmp_path / "g.csv")}
    first_bad = min(v for v, ok in held.items() if not ok)
    assert found.good.value < first_bad and all(held[v] for v in values if v < found.good.value)
    # bisection from [0, 0.4] evaluates 0.2, 0.1, ...: its first failing value is the grid's (0.1 s)
    assert found.bad.value == pytest.approx(first_bad, abs=1e-12) and not held[round(found.bad.value, 2)]
