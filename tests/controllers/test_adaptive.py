"""Online adaptation's prediction model: the input map M of a robot with scaled wheels and track, checked
against wheel kinematics and the MuJoCo robot, and the NLMPC's predictions through it (both models)."""

import numpy as np
import pytest
from test_dynamic_model import ACCEL, X0, ramp_rollout

from nlmpc_mj import drive, load_config, robot, unicycle
from nlmpc_mj.config.schema import ControllerConfig
from nlmpc_mj.controllers.nlmpc import Nlmpc
from nlmpc_mj.loggers import NullLogger
from nlmpc_mj.loop import simulate
from nlmpc_mj.plants import make_plant
from nlmpc_mj.references import make_reference

SCALES = (0.95, 1.1, 1.2)
"""(left radius, right radius, track) / nominal."""
DESC = robot.describe()


def input_map(left: float = 1.0, right: float = 1.0, track: float = 1.0) -> np.ndarray:
    return drive.input_map(np.array([left, right, track]), DESC.track_width)


def by_wheels(command, left, right, track):
    """(u, w) of a robot whose wheels turn at the nominal robot's wheel speeds for ``command``."""
    w_left, w_right = robot.wheel_speeds(command[0], command[1], DESC)
    rim_left, rim_right = left * DESC.wheel_radius * w_left, right * DESC.wheel_radius * w_right
    return np.array([(rim_left + rim_right) / 2, (rim_right - rim_left) / (track * DESC.track_width)])


@pytest.mark.parametrize("command", [(0.3, 0.0), (0.0, 1.0), (0.3, 0.6), (-1.0, 2.5)])
@pytest.mark.parametrize("scales", [SCALES, (1.0, 1.0, 1.0), (1.05, 0.9, 0.8)])
def test_input_map_is_the_wheel_kinematics_of_the_scaled_robot(command, scales):
    np.testing.assert_allclose(input_map(*scales) @ np.array(command), by_wheels(command, *scales), atol=1e-14)


def test_the_nominal_robots_map_is_the_identity():
    np.testing.assert_array_equal(input_map(), np.eye(2))


def test_input_map_predicts_the_mujoco_robots_velocities():
    """An arc commanded for 2 s on the MuJoCo robot with right wheel x1.1 and track x1.2: its mean velocity
    over the second second is M @ command within 2% (the nominal velocity loop's own steady error under
    load is up to 1.7%, docs/mujoco_plant.md), while the command itself is 5% off in u and 15% in w."""
    overrides = [
        'plant.type="mujoco"',
        "plant.mismatch.wheel_radius_right_scale=1.1",
        "plant.mismatch.track_width_scale=1.2",
        "initial_state=[0.0, 0.0, 0.0]",
    ]
    cfg = load_config("paper/fig07_exponential", overrides)
    plant = make_plant(cfg)
    command = np.array([0.3, 0.6])
    plant.apply(command)
    steps = round(1.0 / cfg.plant.timestep)
    plant.advance(steps)
    poses = plant.advance(steps)
    start, end = poses[0], poses[-1]
    time = (len(poses) - 1) * cfg.plant.timestep
    w = (end[2] - start[2]) / time
    chord = np.linalg.norm(end[:2] - start[:2])
    half = 0.5 * (end[2] - start[2])
    u = chord / np.sinc(half / np.pi) / time  # the arc's length from its chord
    expected = input_map(1.0, 1.1, 1.2) @ command
    np.testing.assert_allclose([u, w], expected, rtol=0.02)
    assert abs(u - command[0]) > 0.04 * command[0] and abs(w - command[1]) > 0.1 * command[1]


def controller(model: str, adaptive: bool, **kw) -> Nlmpc:
    cfg = ControllerConfig(
        dt=0.2,
        prediction_horizon=10,
        control_horizon=10,
        weight_growth=2.0,
        model=model,
        accel_max=ACCEL if model == "dynamic" else None,
        jit=False,
        **kw,
    )
    reference = make_reference(load_config("paper/fig07_exponential").reference, 20.0)
    return Nlmpc(cfg, reference, np.array([0.1, 0.1]), adaptive=adaptive)


@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_with_the_identity_it_solves_as_the_nlmpc_without_adaptation(model):
    _, plain = controller(model, False).compute(0.0, X0)
    adaptive = controller(model, True)
    np.testing.assert_array_equal(adaptive.input_map, np.eye(2))  # until set
    _, same = adaptive.compute(0.0, X0)
    np.testing.assert_allclose(same.predicted_inputs, plain.predicted_inputs, atol=1e-9)
    np.testing.assert_allclose(same.predicted_states, plain.predicted_states, atol=1e-9)
    assert same.cost == pytest.approx(plain.cost, rel=1e-9)


@pytest.mark.parametrize("transcription", ["single_shooting", "multiple_shooting"])
@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_predictions_are_the_scaled_robots_response_to_the_commands(model, transcription):
    """The prediction through the true map of a scaled robot equals an independent rollout of that robot:
    the exact unicycle on M @ u (for the dynamic model, on M @ the velocity ramps)."""
    M = input_map(*SCALES)
    c = controller(model, True, transcription=transcription)
    c.set_input_map(M)
    _, record = c.compute(0.0, X0)
    assert record.success
    U = record.predicted_inputs
    if model == "kinematic":
        expected = unicycle.rollout(X0, U @ M.T, 0.2)
        tol = 1e-12
    else:
        expected = ramp_rollout(X0, [0.1, 0.1], U, 0.2, input_map=M)
        tol = 1e-6
    np.testing.assert_allclose(record.predicted_states, expected, rtol=0, atol=tol)
    # The map changes the plan: the nominal controller plans other inputs from the same state.
    _, nominal = controller(model, False, transcription=transcription).compute(0.0, X0)
    assert np.max(np.abs(nominal.predicted_inputs - U)) > 1e-2


def test_set_input_map_is_used_from_the_next_solve_and_checked():
    c = controller("kinematic", True)
    _, before = c.compute(0.0, X0)
    c.set_input_map(2.0 * np.eye(2))  # the robot goes twice as fast as commanded
    _, after = c.compute(0.0, X0)
    np.testing.assert_allclose(after.predicted_states, unicycle.rollout(X0, 2.0 * after.predicted_inputs, 0.2))
    assert not np.allclose(after.predicted_inputs, before.predicted_inputs, atol=1e-3)
    with pytest.raises(ValueError, match="finite 2x2"):
        c.set_input_map(np.eye(3))
    with pytest.raises(ValueError, match="finite 2x2"):
        c.set_input_map([[1.0, np.nan], [0.0, 1.0]])
    with pytest.raises(ValueError, match="adaptive=True"):
        controller("kinematic", False).set_input_map(np.eye(2))


@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_the_true_map_removes_the_tracking_offset_of_a_larger_right_wheel(model):
    """fig. 11 in MuJoCo with the right wheel x1.1, started on the circle: the nominal model tracks 4.8 mm
    off (5.5 mm dynamic); with M set to the true map, the mean tracking error after 15 s is below 0.2 mm
    (measured 0.12 and 0.092 mm, docs/controller.md)."""
    overrides = [
        "plant.mismatch.wheel_radius_right_scale=1.1",
        "initial_state=[0.0, 0.2, 0.0]",
        "duration=20.0",
        f'controller.model="{model}"',
    ]
    cfg = load_config("mujoco/fig11_tracking_exponential", overrides)
    reference = make_reference(cfg.reference, cfg.duration + 10.0)
    errors = []
    for adaptive in (False, True):
        nlmpc = Nlmpc(cfg.controller, reference, np.array(cfg.initial_input), adaptive=adaptive)
        if adaptive:
            nlmpc.set_input_map(input_map(1.0, 1.1, 1.0))
        result = simulate(cfg, make_plant(cfg), nlmpc, reference, NullLogger())
        late = result.times >= 15.0
        errors.append(float(np.mean(np.linalg.norm(result.poses[late, :2] - result.refs[late, :2], axis=1))))
    assert errors[0] > 4e-3
    assert errors[1] < 2e-4
