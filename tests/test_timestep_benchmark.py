"""benchmarks/timestep.py's core on a tiny study (one experiment, 2 steps, 3 draws, 1 s runs): its contact time
constants against MuJoCo's documented clamp max(solref[0], 2 x step) of the robot file's own solref, its change of
the integrated error against two runs made here, and its pass/fail flips with Wilson's interval by hand."""

import math

import mujoco
import pytest
from benchmark_scripts import load
from paths import MJCF, ROOT

from nlmpc_mj import load_config, run_experiment

STEPS = (0.002, 0.004)
SHORT = ["duration=1.0"]


def _benchmark():
    return load("timestep")


@pytest.fixture(scope="module")
def bench():
    return _benchmark()


@pytest.fixture(scope="module")
def report(bench):
    variants = tuple(bench.Variant(h) for h in STEPS)
    experiments = {"paper/fig07_exponential": ROOT / "experiments" / "paper" / "fig07_exponential.toml"}
    return bench.study(
        variants,
        experiments,
        draws=3,
        controllers=("nlmpc_exponential",),
        workers=1,
        overrides=SHORT,
        mc_overrides={"duration": 1.0},
    )


@pytest.mark.slow
def test_the_contact_time_constant_is_the_robots_solref_clamped_to_two_steps(report):
    own = mujoco.MjModel.from_xml_path(str(MJCF / "diffdrive.xml"))
    solref = min(own.geom(f"{side}_wheel_collision").solref[0] for side in ("left", "right"))
    for h in STEPS:
        contact = report["contact"][f"{1e3 * h:g}ms_implicitfast"]
        assert contact["solref_timeconst"] == pytest.approx(solref)
        assert contact["effective_timeconst"] == pytest.approx(max(solref, 2 * h))
        assert contact["clamped"] == (2 * h > solref)
    assert not report["rule"]["verdicts"]["4ms_implicitfast"]["contact_timeconst"]  # 0.004 s < 2 x 4 ms


@pytest.mark.slow
def test_the_integrated_errors_change_is_that_of_two_runs_made_here(report):
    errors = [
        run_experiment(
            load_config("paper/fig07_exponential", ["plant.type='mujoco'", f"plant.timestep={h}", *SHORT])
        ).metrics["integrated_error"]
        for h in STEPS
    ]
    entry = report["paper"]["experiments"]["paper/fig07_exponential"]["4ms_implicitfast"]
    assert entry["relative_change"]["integrated_error"] == pytest.approx((errors[1] - errors[0]) / abs(errors[0]))
    worst = report["paper"]["max_abs_rel_integrated_error"]["paper"]["4ms_implicitfast"]
    assert worst["value"] == pytest.approx(abs(errors[1] - errors[0]) / abs(errors[0]))
    assert report["montecarlo"]["nlmpc_exponential"]["2ms_implicitfast"]["draws"] == 3


def test_flips_count_the_draws_whose_verdict_changed_with_wilsons_interval(bench):
    reference = {1: True, 2: True, 3: False, 4: True, 5: False}
    other = {1: True, 2: False, 3: False, 4: True, 6: True}  # draws 5 and 6 are in one only: left out
    out = bench.flips(reference, other)
    n, k, z = 4, 1, 1.959963984540054
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    assert (out["draws"], out["changed"], out["fraction"]) == (n, k, p)
    assert out["ci95"] == pytest.approx([centre - half, centre + half])


def _report(bench, changes, feasible_flips=0.0, chaotic=(0.1, 0.5), solref=0.02, feasible_in_scope=True):
    """A report with steps 0.5 (the reference), 1, 2 and 4 ms: one experiment within the robot's limits whose
    integrated error changes by ``changes`` [relative] per step, one paper experiment that changes by 50%, a
    Monte Carlo controller within the limits flipping ``feasible_flips`` of its draws, and one beyond them
    flipping ``chaotic[0]`` of its draws with McNemar p ``chaotic[1]``."""
    steps = (0.0005, 0.001, 0.002, 0.004)
    variants = tuple(bench.Variant(h) for h in steps)
    labels = [v.label for v in variants]
    paper = {
        "mujoco/feasible": {
            lb: {"relative_change": {"integrated_error": c}} for lb, c in zip(labels, changes, strict=True)
        },
        "paper/chaotic": {
            lb: {"relative_change": {"integrated_error": 0.5 if i else 0.0}} for i, lb in enumerate(labels)
        },
    }
    montecarlo = {
        "feasible": {lb: {"fraction": feasible_flips if i else 0.0, "mcnemar_p": 1.0} for i, lb in enumerate(labels)},
        "chaotic": {
            lb: {"fraction": chaotic[0] if i else 0.0, "mcnemar_p": chaotic[1] if i else 1.0}
            for i, lb in enumerate(labels)
        },
    }
    report = {
        "within_limits": {
            "experiments": {"mujoco/feasible": True, "paper/chaotic": False},
            "montecarlo": {"feasible": feasible_in_scope, "chaotic": False},
        },
        "montecarlo": montecarlo,
        "paper": {"experiments": paper},
        "contact": {lb: {"solref_timeconst": solref} for lb in labels},
    }
    return report, variants


def test_the_rule_picks_the_coarsest_step_whose_finer_steps_all_pass(bench):
    report, variants = _report(bench, changes=(0.0, 0.005, 0.02, 0.005))  # 4 ms within 1% by chance, 2 ms not
    rule = bench.choose_default(report, variants)
    assert rule["chosen"] == "1ms_implicitfast"
    assert rule["verdicts"]["4ms_implicitfast"] == {
        "agreement": True,
        "integrated_error": True,
        "contact_timeconst": True,
    }


def test_the_literal_rule_judges_every_draw_and_paper_experiment_so_a_chaotic_one_leaves_only_the_reference(bench):
    report, variants = _report(bench, changes=(0.0, 0.005, 0.005, 0.005))
    rule = bench.choose_default(report, variants)
    assert rule["chosen"] == "4ms_implicitfast"
    assert rule["literal"]["chosen"] == "0.5ms_implicitfast"
    assert not rule["literal"]["verdicts"]["1ms_implicitfast"]["agreement"]  # 10% of the chaotic draws flip


def test_a_pass_rate_beyond_the_limits_that_differs_or_an_empty_scope_fails_agreement(bench):
    report, variants = _report(bench, changes=(0.0, 0.0, 0.0, 0.0), chaotic=(0.1, 0.01))
    assert not bench.choose_default(report, variants)["verdicts"]["1ms_implicitfast"]["agreement"]
    report, variants = _report(bench, changes=(0.0, 0.0, 0.0, 0.0), feasible_in_scope=False)
    assert bench.choose_default(report, variants)["chosen"] is None  # nothing judged per draw: no step passes


def test_a_contact_time_constant_below_two_steps_fails(bench):
    report, variants = _report(bench, changes=(0.0, 0.0, 0.0, 0.0), solref=0.004)
    rule = bench.choose_default(report, variants)
    assert rule["chosen"] == "2ms_implicitfast"  # 4 ms < 2 x 4 ms
