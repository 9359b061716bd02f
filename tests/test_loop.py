"""The closed loop: its wall time split into physics, solver and the rest; solves called through buffers."""

import numpy as np
import pytest
from paths import MUJOCO

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.controllers import make_controller
from nlmpc_mj.controllers.solvers import BufferedCall
from nlmpc_mj.references import make_reference


def check_split(metrics, parts):
    split = metrics["time_split"]
    assert set(split) == parts
    assert all(v >= 0.0 for v in split.values())
    total = split["physics"] + split["solver"] + split["other"]
    assert total <= metrics["wall_time"] + 1e-9
    assert total == pytest.approx(metrics["wall_time"], rel=1e-9)  # "other" is the rest, not a guess
    return split


def test_a_mujoco_run_splits_its_wall_time_and_names_the_simulator_share():
    cfg = load_config(MUJOCO / "fig07_exponential.toml", ["duration=1.0"])
    split = check_split(run_experiment(cfg).metrics, {"physics", "solver", "other", "physics_step"})
    assert 0.0 < split["physics_step"] <= split["physics"]
    assert split["solver"] > 0.0


def test_a_kinematic_run_splits_its_wall_time_without_a_simulator_share(paper_config):
    metrics = run_experiment(paper_config("fig07_exponential", "duration=1.0")).metrics
    check_split(metrics, {"physics", "solver", "other"})


def test_a_delayed_input_and_a_failed_run_still_split_their_time(paper_config):
    delayed = run_experiment(paper_config("fig07_exponential", "plant.mismatch.computation_delay=0.1", "duration=1.0"))
    check_split(delayed.metrics, {"physics", "solver", "other"})
    pushed = load_config(
        MUJOCO / "fig07_exponential.toml", ["plant.mismatch.push={time=0.5, force=[0.0, 5000.0], duration=0.5}"]
    )
    failed = run_experiment(pushed).metrics
    assert failed["status"] == "failed"
    check_split(failed, {"physics", "solver", "other", "physics_step"})


def test_a_buffered_call_returns_what_a_plain_call_returns_with_the_same_stats(paper_config):
    """The controller solves through a FunctionBuffer: same output and statistics as a plain call."""
    cfg = paper_config("fig07_exponential")
    controller = make_controller(cfg, make_reference(cfg.reference, 20.0))
    sample = controller._sample
    call = BufferedCall(sample)
    rng = np.random.default_rng(0)
    for _ in range(5):
        z = np.concatenate([rng.normal(size=3), [0.1, 0.1], np.zeros(3 * 10), rng.normal(0.0, 0.3, 2 * 10)])
        out = call(z)
        plain = sample(z).full().ravel()
        np.testing.assert_array_equal(out, plain)
        assert call.stats()["iter_count"] == sample.stats()["iter_count"]
        assert call.stats()["return_status"] == sample.stats()["return_status"]


def test_a_failed_buffered_evaluation_raises_like_a_plain_call_and_the_next_one_is_unaffected(paper_config):
    cfg = paper_config("fig07_exponential")
    controller = make_controller(cfg, make_reference(cfg.reference, 20.0))
    call = BufferedCall(controller._sample)
    z = np.concatenate([[-0.5, 0.5, 1.0, 0.1, 0.1], np.zeros(3 * 10), np.tile([0.1, 0.1], 10)])
    bad = z.copy()
    bad[0] = np.inf
    with pytest.raises(RuntimeError, match="nlmpc_sample"):
        controller._sample(bad)
    with pytest.raises(RuntimeError, match="nlmpc_sample"):
        call(bad)
    np.testing.assert_array_equal(call(z), controller._sample(z).full().ravel())
    _, record = controller.compute(0.0, np.array([np.inf, 0.5, 1.0]))
    assert not record.success and "error: non-finite parameters" in record.status  # CasADi's "return code 1"


@pytest.mark.parametrize("overrides", [[], ['controller.solver="ipopt"'], ["controller.qp_retry=false"]])
def test_solver_warnings_are_counted_by_status_and_nothing_is_printed(paper_config, capfd, overrides):
    """Fig. 9 with a 3-sample horizon cannot meet its terminal constraint: every solve fails. The failed solves
    (and those the qrqp retry finished) are counted by status in metrics.json, and no solver prints a line."""
    cfg = paper_config(
        "fig09_exponential_terminal_constraint",
        "controller.prediction_horizon=3",
        "controller.control_horizon=3",
        "duration=2.0",
        *overrides,
    )
    capfd.readouterr()
    result = run_experiment(cfg)
    out, err = capfd.readouterr()
    assert out == "" and [line for line in err.splitlines() if not line.startswith("note: compiling")] == []
    records = [r for r in result.control.records if r is not None]
    independent: dict[str, int] = {}
    for r in records:
        if not r.success or r.status.startswith("qrqp retry"):
            independent[r.status] = independent.get(r.status, 0) + 1
    solver = result.metrics["warnings"]["solver"]
    assert solver == independent and sum(solver.values()) >= result.metrics["solver_failures"] > 0
    assert result.metrics["warnings"]["physics"] == {}  # the kinematic plant


def test_a_clean_mujoco_run_has_no_warnings(capfd):
    result = run_experiment(load_config("mujoco/fig07_exponential", ["duration=1.0"]))
    assert result.metrics["warnings"] == {"solver": {}, "physics": {}}
    assert capfd.readouterr().err == ""
