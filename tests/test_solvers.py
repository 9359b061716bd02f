"""The solve paths: SQP (with and without jit) reaches IPOPT's closed loop; RTI runs one iteration per
sample; jit falls back cleanly without a compiler; failure handling is unchanged."""

import numpy as np
import pytest

from nlmpc_mj import run_experiment
from nlmpc_mj.controllers import solvers


@pytest.mark.parametrize("stem", ["fig07_exponential", "fig11_tracking_exponential"])
@pytest.mark.parametrize(
    "overrides",
    [
        ['controller.solver="sqp"'],
        ['controller.solver="sqp"', 'controller.transcription="multiple_shooting"'],
        ['controller.solver="sqp"', "controller.jit=true"],
    ],
    ids=["sqp", "sqp-multiple-shooting", "sqp-jit"],
)
def test_fast_solver_reaches_the_ipopt_closed_loop(paper_config, stem, overrides):
    reference = run_experiment(paper_config(stem, 'controller.solver="ipopt"'))
    fast = run_experiment(paper_config(stem, *overrides))
    assert np.max(np.abs(fast.poses - reference.poses)) <= 1e-3
    assert fast.metrics["solver_failures"] == 0


def test_rti_takes_one_iteration_per_sample_and_still_converges(paper_config):
    reference = run_experiment(paper_config("fig07_exponential", 'controller.solver="ipopt"'))
    rti = run_experiment(paper_config("fig07_exponential", 'controller.solver="rti"'))
    assert max(r.iterations for r in rti.control.records) == 1  # 0 where the warm start was already a KKT point
    assert rti.metrics["solver_failures"] == 0
    assert rti.metrics["final_position_error"] < 0.01
    # Its loss: measured 0.0867 against IPOPT's 0.0579 (+50%); a bound that would catch a broken RTI.
    assert (
        reference.metrics["integrated_error"]
        < rti.metrics["integrated_error"]
        < 2 * reference.metrics["integrated_error"]
    )


def test_jit_without_a_compiler_falls_back_to_the_same_result(paper_config, monkeypatch):
    plain = run_experiment(paper_config("fig07_exponential"))
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.setenv("CC", "no-such-compiler")
    before = len(solvers.jit_fallbacks)
    compiled = run_experiment(paper_config("fig07_exponential", "controller.jit=true"))
    assert solvers.jit_fallbacks[before:] == ["no C compiler on PATH"]
    assert compiled.metrics["integrated_error"] == plain.metrics["integrated_error"]


@pytest.mark.parametrize("solver", ["rti", "sqp"])
def test_failure_handling_is_unchanged_for_every_solver(paper_config, solver):
    cfg = paper_config(
        "fig08_terminal_constraint",
        f'controller.solver="{solver}"',
        "initial_state=[2.0, -1.0, 1.0]",
        "controller.prediction_horizon=3",
        "controller.control_horizon=3",
        "duration=2.0",
    )
    r = run_experiment(cfg)
    assert r.metrics["status"] == "completed" and r.metrics["steps"] == 10
    if solver == "sqp":
        assert r.metrics["solver_failures"] == 10
        np.testing.assert_array_equal(np.array(r.control.command), 0.0)
