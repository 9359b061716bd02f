"""The run's signals on the control grid: errors in the reference's frame, the hold of commands, an early end."""

import numpy as np
import pytest

from nlmpc_mj.requirements.signals import PLANT_SIGNALS, SIGNALS, available, run_signals


def test_errors_are_in_the_references_frame_and_the_heading_error_is_wrapped():
    every, n = 5, 3  # 3 samples of 5 steps
    poses = np.zeros((n * every + 1, 3))
    refs = np.zeros_like(poses)
    refs[:, 2] = np.pi / 2  # the reference heads along +y
    poses[:, 0] = 1.0  # the robot 1 m along +x: to the reference's right
    poses[:, 1] = 2.0  # and 2 m ahead
    poses[:, 2] = np.pi / 2 + 2 * np.pi + 0.1  # an extra turn: wrapped away
    commands = np.array([[0.1, 0.0], [0.2, 0.5], [0.3, -0.5]])
    s = run_signals(0.3, 0.1, every, poses, refs, commands)
    assert np.allclose(s["t"], [0.0, 0.1, 0.2, 0.3])
    assert np.allclose(s["along_error"], 2.0) and np.allclose(s["lateral_error"], -1.0)
    assert np.allclose(s["position_error"], np.sqrt(5.0)) and np.allclose(s["heading_error"], 0.1)
    assert np.allclose(s["u"], [0.1, 0.2, 0.3, 0.3]) and np.allclose(s["w"], [0.0, 0.5, -0.5, -0.5])


def test_an_early_end_holds_the_last_sample_and_plant_signals_take_the_peak_or_the_last_step():
    every = 4
    poses = np.zeros((2 * every + 1, 3))  # the run stopped after 2 of 5 samples
    poses[:, 0] = np.arange(len(poses))
    steps = {"tilt": np.array([0.1, 0.5, 0.2, 0.3, 0.0, 0.1, 0.9, 0.2]), "u_achieved": np.arange(8.0)}
    s = run_signals(0.5, 0.1, every, poses, np.zeros_like(poses), np.zeros((2, 2)), steps)
    assert np.allclose(s["x"], [0, 4, 8, 8, 8, 8])
    assert np.allclose(s["tilt"], [0.1, 0.5, 0.9, 0.9, 0.9, 0.9])  # the largest over each interval
    assert np.allclose(s["u_achieved"], [0, 3, 7, 7, 7, 7])  # the step that ends at the sample


def test_the_mujoco_plant_alone_has_the_plant_signals():
    names = {s.name for s in PLANT_SIGNALS}
    assert {s.name for s in available("kinematic")} == {s.name for s in SIGNALS}
    assert names <= {s.name for s in available("mujoco")} and names == {
        "u_achieved",
        "w_achieved",
        "tilt",
        "wheel_slip",
    }


@pytest.mark.parametrize("plant", ["mujoco"])
def test_a_mujoco_runs_plant_signals_agree_with_its_own_statistics(plant):
    """tilt's and wheel_slip's peaks over the run are the plant's max roll/pitch and max slip: the same per-step
    values, reduced per sample interval on the grid, then over the run (a check that the grid's peaks miss no
    step, not of the physics)."""
    from nlmpc_mj import load_config, run_experiment

    cfg = load_config(
        "mujoco/fig07_exponential",
        [
            "duration=4.0",
            'requirements.upright="always(tilt < 0.3)"',
            'requirements.grip="always(wheel_slip < 5.0)"',
            'requirements.moves="eventually[0,4](u_achieved > 0.2)"',
        ],
    )
    m = run_experiment(cfg).metrics
    r = m["requirements"]
    assert r["upright"]["robustness"] == pytest.approx(0.3 - max(m["max_roll"], m["max_pitch"]), abs=1e-12)
    assert r["grip"]["robustness"] == pytest.approx(5.0 - m["wheel_slip"]["max"], abs=1e-12)
    assert r["moves"]["satisfied"] and 0 < r["moves"]["robustness"] < 2.0


def test_docs_list_every_signal_with_its_unit():
    from paths import ROOT

    from nlmpc_mj.requirements.signals import signals_table

    text = (ROOT / "docs" / "requirements.md").read_text(encoding="utf-8")
    assert signals_table() in text, "docs/requirements.md's signal table is out of date: paste signals_table()"
