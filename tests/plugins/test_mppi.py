"""The MPPI plug-in (experiments/plugins/mppi.py): fig. 7's stabilisation, reproducibility, bounds, its
reported cost against criterion (5) recomputed here, and nav2's smoothing and softmax."""

from __future__ import annotations

import dataclasses
import pickle
import sys
import tomllib

import numpy as np
import pytest
from paths import EXPERIMENTS, PAPER
from scipy.signal import savgol_coeffs

from nlmpc_mj import load_config, run_experiment, unicycle
from nlmpc_mj.loggers import NullLogger
from nlmpc_mj.loop import simulate
from nlmpc_mj.plants import make_plant
from nlmpc_mj.references import make_reference

PLUGINS = EXPERIMENTS / "plugins"
sys.path.insert(0, str(PLUGINS))
import mppi  # noqa: E402  (the plug-in, imported from its folder as the config's loader does)

PARAMS = tomllib.loads((PLUGINS / "mppi_fig07.toml").read_text())["controller"]["params"]
"""The shipped config's [controller.params]."""

FINAL_POSITION_TOL = 0.05
"""[m]: seed 0 ends 0.0082 m from the origin at 10 s; over 40 seeds (0-19, 100-119) the largest is 0.033 m
(docs/mppi.md). The bound covers any seed's outcome, in case another platform's rounding changes the
trajectory, and is the robustness study's pass criterion."""
FINAL_HEADING_TOL = 0.1
"""[rad]: seed 0 ends 0.047 rad off; over the same 40 seeds the largest is 0.047 rad."""


def fig07(*overrides: str):
    """Paper fig. 7's config (initial state, setpoint at the origin, criterion and bounds)."""
    return load_config(PAPER / "fig07_exponential.toml", list(overrides))


def run(cfg, **params):
    """Fig. 7 closed loop with the MPPI on the config's plant; (result, controller)."""
    reference = make_reference(cfg.reference, cfg.duration + 5.0)
    controller = mppi.Mppi(cfg, reference, **{**PARAMS, **params})
    return simulate(cfg, make_plant(cfg), controller, reference, NullLogger()), controller


@pytest.fixture(scope="module")
def fig07_run():
    return run(fig07())[0]


def test_stabilises_fig07_start_on_the_kinematic_plant(fig07_run):
    m = fig07_run.metrics
    assert m["status"] == "completed"
    assert m["final_position_error"] < FINAL_POSITION_TOL
    assert abs(m["final_heading_error"]) < FINAL_HEADING_TOL
    start = np.hypot(*fig07().initial_state[:2])
    assert m["final_position_error"] < 0.05 * start


def test_same_seed_same_trajectory_other_seed_another(fig07_run):
    again, _ = run(fig07())
    np.testing.assert_array_equal(again.poses, fig07_run.poses)
    np.testing.assert_array_equal(np.array(again.control.command), np.array(fig07_run.control.command))
    other, _ = run(dataclasses.replace(fig07(), seed=1))
    assert not np.array_equal(other.poses, fig07_run.poses)


def test_inputs_and_plans_within_bounds():
    # Bounds tight enough to be active (fig. 7's own, +-2 m/s and +-3 rad/s, are not reached by the MPPI).
    cfg = fig07("controller.u_bounds=[-0.3, 0.25]", "controller.w_bounds=[-0.5, 0.4]")
    result, _ = run(cfg)
    lo, hi = np.array(cfg.controller.input_lower), np.array(cfg.controller.input_upper)
    commands = np.array(result.control.command)
    assert np.all(commands >= lo) and np.all(commands <= hi)
    for record in result.control.records:
        assert np.all(record.predicted_inputs >= lo) and np.all(record.predicted_inputs <= hi)
    reached = np.isclose(commands, lo) | np.isclose(commands, hi)
    assert reached[:, 0].any() and reached[:, 1].any()  # the bounds bind: they were tested, not slack


def test_rate_bound_holds_on_applied_inputs_and_plans():
    du_max = np.array([0.3, 0.6])
    cfg = fig07("controller.du_max=[0.3, 0.6]")
    result, _ = run(cfg)
    commands = np.vstack([cfg.initial_input, np.array(result.control.command)])
    assert np.all(np.abs(np.diff(commands, axis=0)) <= du_max + 1e-12)
    for record, previous in zip(result.control.records, commands[:-1], strict=True):
        plan = np.vstack([previous, record.predicted_inputs])
        assert np.all(np.abs(np.diff(plan, axis=0)) <= du_max + 1e-12)


def criterion_by_hand(cfg, X, U, refs, u_prev) -> float:
    """Criterion (5) summed term by term in plain loops (the paper's indices)."""
    c = cfg.controller
    Q, P, R, Om = (np.array(M) for M in (c.Q, c.P, c.R, c.terminal_weight))
    J = 0.0
    for l in range(1, c.prediction_horizon + 1):
        e = X[l] - refs[l - 1]
        J += c.weight_growth ** (l - 1) * float(e @ Q @ e)
    e = X[-1] - refs[-1]
    J += float(e @ Om @ e)
    previous = u_prev
    for l in range(c.control_horizon):
        du = U[l] - previous
        J += float(U[l] @ P @ U[l]) + float(du @ R @ du)
        previous = U[l]
    return J


def test_reported_cost_is_criterion_5_of_the_returned_plan():
    # Every term of (5) in play: an input weight, a terminal weight, m < p (inputs held after m).
    cfg = fig07("controller.P=0.05", "controller.terminal_weight=[5.0, 5.0, 1.0]", "controller.control_horizon=6")
    reference = make_reference(cfg.reference, cfg.duration + 5.0)
    controller = mppi.Mppi(cfg, reference, **PARAMS)
    p, m = cfg.controller.prediction_horizon, cfg.controller.control_horizon
    state, u_prev = np.array(cfg.initial_state), np.array(cfg.initial_input)
    for k in range(15):
        t = k * cfg.controller.dt
        command, record = controller.compute(t, state)
        X, U = record.predicted_states, record.predicted_inputs
        assert X.shape == (p + 1, 3) and U.shape == (p, 2)
        np.testing.assert_array_equal(U[m:], np.repeat(U[m - 1 : m], p - m, axis=0))
        np.testing.assert_array_equal(command, U[0])
        np.testing.assert_allclose(X, unicycle.rollout(state, U, cfg.controller.dt), atol=1e-12)
        refs = reference.state(t + cfg.controller.dt * np.arange(1, p + 1))
        assert record.cost == pytest.approx(criterion_by_hand(cfg, X, U, refs, u_prev), rel=1e-12)
        state, u_prev = X[1], command


def test_softmax_at_low_temperature_takes_the_best_sample():
    cfg = fig07()
    reference = make_reference(cfg.reference, 20.0)
    controller = mppi.Mppi(cfg, reference, batch_size=50, temperature=1e-9, gamma=0.0, sgf_order=2)
    state = np.array(cfg.initial_state)
    refs = reference.state(cfg.controller.dt * np.arange(1, 11))
    samples = np.clip(controller.mean + controller.noise, cfg.controller.input_lower, cfg.controller.input_upper)
    costs = [
        criterion_by_hand(cfg, unicycle.rollout(state, V, cfg.controller.dt), V, refs, controller.u_prev)
        for V in samples
    ]
    updated = controller._update(state, refs, controller.mean)
    np.testing.assert_allclose(updated, samples[int(np.argmin(costs))], atol=1e-12)


def test_savitzky_golay_is_nav2s_quadratic_filter():
    coefficients = savgol_coeffs(9, 2)  # SciPy's own least-squares fit
    np.testing.assert_allclose(mppi.SAVITZKY_GOLAY[2], coefficients, atol=1e-12)
    # A quadratic is a fixed point of the quadratic filter wherever the window lies on it.
    k = np.arange(-4, 26, dtype=float)
    quadratic = np.stack([0.01 * k**2 - 0.2 * k + 1.0, -0.02 * k**2 + 0.1 * k], -1)
    history, sequence = quadratic[:4], quadratic[4:]
    smoothed = mppi.savitzky_golay(sequence, history, 2)
    np.testing.assert_allclose(smoothed[:-5], sequence[:-5], atol=1e-12)
    np.testing.assert_array_equal(smoothed[-1], sequence[-1])  # the last point is kept, as nav2
    # Shorter than 21 points: nav2 leaves it alone (fig. 7's m = 10 is not smoothed).
    np.testing.assert_array_equal(mppi.savitzky_golay(sequence[:10], history, 2), sequence[:10])


def test_pickled_controller_continues_identically():
    cfg = fig07()
    reference = make_reference(cfg.reference, 20.0)
    a = mppi.Mppi(cfg, reference, **PARAMS)
    state = np.array(cfg.initial_state)
    a.compute(0.0, state)
    b = pickle.loads(pickle.dumps(a))
    ua, ra = a.compute(0.2, state)
    ub, rb = b.compute(0.2, state)
    np.testing.assert_array_equal(ua, ub)
    np.testing.assert_array_equal(ra.predicted_states, rb.predicted_states)


@pytest.mark.parametrize(
    ("params", "error", "words"),
    [
        ({"batch_sise": 10}, TypeError, "batch_sise; valid: batch_size, iteration_count, temperature"),
        ({"batch_size": 0}, ValueError, "batch_size: must be an integer >= 1"),
        ({"temperature": -1.0}, ValueError, "temperature: must be a number > 0"),
        ({"sgf_order": 3}, ValueError, "sgf_order: must be 1 or 2"),
        ({"regenerate_noises": "yes"}, ValueError, "regenerate_noises: must be true or false"),
    ],
)
def test_bad_params_say_which_and_what_is_valid(params, error, words):
    cfg = fig07()
    with pytest.raises(error, match=words):
        mppi.Mppi(cfg, make_reference(cfg.reference, 20.0), **params)


def test_shipped_files_use_one_parameter_set():
    """mppi_fig07.toml's [controller.params] are the MuJoCo config's and every sweep file's ``mppi``."""
    assert tomllib.loads((PLUGINS / "mppi_fig07_mujoco.toml").read_text())["controller"]["params"] == PARAMS
    sweeps = sorted(PLUGINS.glob("*_mppi.toml"))
    assert sweeps
    for path in sweeps:
        assert tomllib.loads(path.read_text())["controllers"]["mppi"]["controller.params"] == PARAMS, path.name


def test_shipped_config_runs_the_plugin_as_the_direct_call(fig07_run):
    """mppi_fig07.toml through the loader and the registry: fig. 7 with the MPPI, the same trajectory."""
    cfg = load_config(PLUGINS / "mppi_fig07.toml")
    assert cfg.controller.type == "mppi:Mppi" and cfg.controller.params == PARAMS
    result = run_experiment(cfg)
    assert type(result.control.records[0]).__name__ == "SolveRecord"
    np.testing.assert_array_equal(result.poses, fig07_run.poses)


def test_non_finite_measurement_applies_the_last_plan_shifted():
    cfg = fig07()
    controller = mppi.Mppi(cfg, make_reference(cfg.reference, 20.0), **PARAMS)
    _, first = controller.compute(0.0, np.array(cfg.initial_state))
    command, record = controller.compute(0.2, np.array([np.nan, 0.0, 0.0]))
    assert not record.success and record.fallback
    np.testing.assert_array_equal(command, first.predicted_inputs[1])
    command, record = controller.compute(0.4, np.array(cfg.initial_state))  # recovers at once
    assert record.success and np.all(np.isfinite(command))


def test_mujoco_config_stabilises_the_robot():
    """mppi_fig07_mujoco.toml (seed 0) ends 0.0103 m and 0.048 rad off (docs/mppi.md): the kinematic
    test's tolerances hold on the MJCF robot too, with no bound violated."""
    result = run_experiment(load_config(PLUGINS / "mppi_fig07_mujoco.toml"))
    m = result.metrics
    assert m["status"] == "completed" and m["input_bound_violations"] == 0
    assert m["final_position_error"] < FINAL_POSITION_TOL
    assert abs(m["final_heading_error"]) < FINAL_HEADING_TOL
