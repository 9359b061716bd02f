"""The MuJoCo plant: each mismatch key does what it says, failures end the run, closed loops work."""

import math

import numpy as np
import pytest
from paths import MUJOCO

from nlmpc_mj import load_config, robot, run_experiment
from nlmpc_mj.plants.mujoco_plant import MujocoPlant

NOMINAL = robot.describe()
"""The default robot's nominal parameters, read from its MJCF."""


def plant(*overrides, initial=(0.0, 0.0, 0.0), seed=0):
    cfg = load_config(
        "t.toml", ['plant.type="mujoco"', f"initial_state={list(initial)}", f"seed={seed}", *overrides], text=""
    )
    return MujocoPlant(cfg)


def drive(p, u, w, seconds):
    p.apply(np.array([u, w]))
    return p.advance(round(seconds / p.timestep))


def steady_rates(poses, h, last=1.0):
    """Mean speed [m/s] and yaw rate [rad/s] over the last ``last`` seconds."""
    n = int(last / h)
    seg = poses[-n:]
    dist = np.sum(np.hypot(*np.diff(seg[:, :2], axis=0).T))
    return dist / ((n - 1) * h), (seg[-1, 2] - seg[0, 2]) / ((n - 1) * h)


def held_rates(p, u, w, seconds):
    """Mean speed [m/s] and yaw rate [rad/s] over the last second of holding (u, w) for ``seconds``."""
    return steady_rates(drive(p, u, w, seconds), p.timestep)


def test_track_width_scale_lowers_the_yaw_rate():
    _, w0 = held_rates(plant(), 0.0, 1.0, 3.0)
    _, w1 = held_rates(plant("plant.mismatch.track_width_scale=1.2"), 0.0, 1.0, 3.0)
    assert w1 / w0 == pytest.approx(1 / 1.2, rel=0.02)


def test_larger_wheels_raise_the_speed_by_their_scale():
    v0, _ = held_rates(plant(), 0.3, 0.0, 3.0)
    big = plant("plant.mismatch.wheel_radius_left_scale=1.1", "plant.mismatch.wheel_radius_right_scale=1.1")
    v1, _ = held_rates(big, 0.3, 0.0, 3.0)
    assert v1 / v0 == pytest.approx(1.1, rel=0.02)


def test_a_larger_right_wheel_curves_left_at_the_kinematic_rate():
    _, w = held_rates(plant("plant.mismatch.wheel_radius_right_scale=1.05"), 0.3, 0.0, 4.0)
    spin = 0.3 / NOMINAL.wheel_radius  # both wheels commanded at this speed [rad/s]
    expected = NOMINAL.wheel_radius * spin * 0.05 / NOMINAL.track_width  # (r_R - r_L) spin / b
    assert w > 0
    assert w == pytest.approx(expected, rel=0.1)


def test_noise_is_reproducible_from_the_seed():
    def measurements(seed):
        p = plant("plant.mismatch.sensor_noise_std=[0.01, 0.01, 0.02]", seed=seed)
        out = []
        for _ in range(5):
            drive(p, 0.2, 0.3, 0.1)
            out.append(p.measure())
        return np.array(out), p

    a, pa = measurements(1)
    b, _ = measurements(1)
    c, _ = measurements(2)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    errors = np.array([pa.measure() - pa.pose() for _ in range(2000)])
    np.testing.assert_allclose(errors.std(axis=0), [0.01, 0.01, 0.02], rtol=0.1)


def speed_time_constant(p, target=0.05):
    """Time [s] for the chassis to reach 63% of a small speed step (no torque saturation)."""
    poses = drive(p, target, 0.0, 1.0)
    speed = np.hypot(*np.diff(poses[:, :2], axis=0).T) / p.timestep
    return (np.argmax(speed >= 0.632 * target) + 1) * p.timestep


def test_lower_kv_slows_the_velocity_loop():
    t0 = speed_time_constant(plant())
    t1 = speed_time_constant(plant("plant.mismatch.actuator_kv_scale=0.25"))
    assert t1 / t0 == pytest.approx(4.0, rel=0.25)  # first-order loop: tau = I_eff / kv


def test_torque_limit_sets_the_acceleration():
    """Saturated torque: a = 2 tau / (r m_eff), m_eff = m + 2 I_wheel / r^2."""
    for scale in (1.0, 2.0):
        p = plant("plant.mismatch.wheel_torque_limit=0.05", f"plant.mismatch.chassis_mass_scale={scale}")
        poses = drive(p, 1.0, 0.0, 0.3)
        v = np.hypot(*np.diff(poses[:, :2], axis=0).T) / p.timestep
        accel = (v[120] - v[20]) / (100 * p.timestep)
        mass = NOMINAL.chassis_mass * scale + 2 * NOMINAL.wheel_mass
        m_eff = mass + 2 * p.model.body("left_wheel").inertia[1] / NOMINAL.wheel_radius**2
        assert accel == pytest.approx(2 * 0.05 / (NOMINAL.wheel_radius * m_eff), rel=0.05)


def test_com_offset_moves_the_centre_of_mass():
    p0, p1 = plant(), plant("plant.mismatch.com_offset=[0.02, -0.01]")
    np.testing.assert_allclose(p1.model.body("chassis").ipos[:2] - p0.model.body("chassis").ipos[:2], [0.02, -0.01])


def test_low_wheel_friction_slips():
    nominal = plant()
    icy = plant("plant.mismatch.wheel_friction=[0.05, 0.0, 0.0]")
    for p in (nominal, icy):
        drive(p, 2.0, 0.0, 0.5)
    assert icy.metrics()["wheel_slip"]["max"] > 10 * nominal.metrics()["wheel_slip"]["max"]


def test_floor_slope_makes_the_velocity_loop_creep_downhill():
    """Holding against the slope needs m g sin(a) r / 2 per wheel; a P loop gives it with a speed
    error tau / kv, so the robot creeps at m g sin(a) r^2 / (2 kv). Too little torque: it rolls away."""
    p = plant("plant.mismatch.floor_slope=10.0")
    held = drive(p, 0.0, 0.0, 1.0)
    creep = (held[-1, 0] - held[-1 - round(0.5 / p.timestep), 0]) / 0.5  # over the last 0.5 s
    mass = NOMINAL.chassis_mass + 2 * NOMINAL.wheel_mass
    expected = mass * 9.81 * np.sin(np.radians(10.0)) * NOMINAL.wheel_radius**2 / (2 * NOMINAL.kv)
    assert creep == pytest.approx(expected, rel=0.05)
    weak = drive(plant("plant.mismatch.floor_slope=10.0", "plant.mismatch.wheel_torque_limit=0.01"), 0.0, 0.0, 1.0)
    assert weak[-1, 0] > 10 * held[-1, 0]  # downhill is +x


def test_measurement_delay_returns_the_old_pose():
    p = plant("plant.mismatch.measurement_delay=0.05")
    poses = drive(p, 0.5, 0.0, 0.5)
    np.testing.assert_allclose(p.measure(), poses[-1 - round(0.05 / p.timestep)])


def test_actuation_delay_uses_mujocos_actuator_delay():
    p = plant("plant.mismatch.actuation_delay=0.04")
    assert p.model.actuator_delay[0] == pytest.approx(0.04)
    p.apply(np.array([0.3, 0.0]))
    delay = round(0.04 / p.timestep)  # steps
    speeds = []
    for _ in range(2 * delay):
        p.advance(1)
        speeds.append(p.data.qvel[6])
    # Still for the first 90% of the delay, turning once it has passed.
    assert max(abs(s) for s in speeds[: delay - delay // 10]) < 0.05 and speeds[-1] > 1.0


def test_push_displaces_the_robot_and_an_absurd_one_ends_the_run_as_failed():
    # Sideways, friction holds it (5 N < mu N = 11 N); forwards, 20 N beats the 8.6 N the wheels can hold.
    side = drive(plant("plant.mismatch.push={time=0.1, force=[0.0, 5.0], duration=0.2}"), 0.0, 0.0, 1.0)
    ahead = drive(plant("plant.mismatch.push={time=0.1, force=[20.0, 0.0], duration=0.2}"), 0.0, 0.0, 1.0)
    assert abs(side[-1, 1]) < 1e-3
    assert ahead[-1, 0] > 0.01
    r = run_experiment(
        load_config(
            "t.toml",
            ['plant.type="mujoco"', "plant.mismatch.push={time=1.0, force=[0.0, 5000.0], duration=0.5}"],
            text="",
        )
    )
    assert r.metrics["status"] == "failed"
    assert r.metrics["failure_reason"] in ("tipped", "left the floor") or r.metrics["failure_reason"].startswith(
        "physics"
    )
    assert r.times[-1] < 2.0 and np.all(np.isfinite(r.poses))


def test_circle_tracking_for_two_and_a_half_laps():
    """Yaw unwrapping: 25 s on the circle, within 0.03 m of it after the transient."""
    r = run_experiment(load_config(MUJOCO / "fig11_tracking_exponential.toml"))
    assert r.metrics["status"] == "completed"
    late = r.times > 15.0
    err = np.hypot(*(r.poses[late, :2] - r.refs[late, :2]).T)
    assert err.max() < 0.03
    assert r.poses[-1, 2] == pytest.approx(2.5 * 2 * np.pi, abs=0.05)  # 2.5 laps, heading unwrapped


def test_computation_delay_holds_the_previous_input(paper_config):
    r = run_experiment(paper_config("fig07_exponential", "plant.mismatch.computation_delay=0.1", "duration=1.0"))
    # The plant starts at rest with zero command; the first input arrives after 0.1 s.
    early = r.times <= 0.1 + 1e-9
    np.testing.assert_allclose(r.poses[early], [[-0.5, 0.5, 1.0]] * int(early.sum()))
    assert not np.allclose(r.poses[r.times > 0.15][0], [-0.5, 0.5, 1.0])
    measured = run_experiment(paper_config("fig07_exponential", 'plant.mismatch.computation_delay="measured"'))
    assert measured.metrics["computation_overruns"] == 0
    assert measured.metrics["final_position_error"] < 0.02


def test_rotations_and_euler_angles_match_mujoco():
    import mujoco

    from nlmpc_mj.plants.mujoco_plant import euler, rotations

    quats = np.random.default_rng(0).normal(size=(20, 4))
    quats /= np.linalg.norm(quats, axis=1)[:, None]
    for q, R in zip(quats, rotations(quats), strict=True):
        expected = np.zeros(9)
        mujoco.mju_quat2Mat(expected, q)
        np.testing.assert_allclose(R, expected.reshape(3, 3), atol=1e-12)
    yaw = np.pi / 3
    np.testing.assert_allclose(euler(np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])), [[yaw, 0, 0]], atol=1e-12)


def test_a_noisy_run_is_reproduced_by_its_seed_and_changed_by_another():
    def run(seed):
        cfg = load_config(
            MUJOCO / "fig07_exponential.toml",
            ["plant.mismatch.sensor_noise_std=[0.005, 0.005, 0.01]", f"seed={seed}", "duration=3.0"],
        )
        return run_experiment(cfg).metrics

    a, b, c = run(3), run(3), run(4)
    assert a["integrated_error"] == b["integrated_error"] and a["final_state"] == b["final_state"]
    assert a["integrated_error"] != c["integrated_error"]


def test_vectorised_body_poses_equal_mj_kinematics():
    import mujoco

    p = plant("plant.mismatch.track_width_scale=1.1", initial=(0.2, -0.1, 0.7))
    drive(p, 0.4, 1.5, 0.5)
    qpos = p.data.qpos[None].copy()
    pos, quat = p.body_poses(qpos)
    scratch = mujoco.MjData(p.model)
    scratch.qpos[:] = qpos[0]
    mujoco.mj_kinematics(p.model, scratch)
    np.testing.assert_allclose(pos[0], scratch.xpos, atol=1e-12)
    np.testing.assert_allclose(
        quat[0] * np.sign(quat[0][:, :1]), scratch.xquat * np.sign(scratch.xquat[:, :1]), atol=1e-12
    )


def test_the_rollout_hot_path_equals_stepping_with_mj_step():
    """advance() steps hold intervals with a persistent mujoco.rollout.Rollout; a plain loop must agree."""
    import mujoco

    cfg = load_config(MUJOCO / "fig07_exponential.toml")
    fast, slow = MujocoPlant(cfg), MujocoPlant(cfg)
    for command in ([0.5, 1.0], [-0.3, -2.0]):
        fast.apply(np.array(command))
        slow.apply(np.array(command))
        poses = fast.advance(100)
        expected = []
        for _ in range(100):
            mujoco.mj_step(slow.model, slow.data)
            expected.append(slow.data.qpos[:2].copy())
        np.testing.assert_array_equal(poses[:, :2], np.array(expected))
        np.testing.assert_array_equal(fast.data.qpos, slow.data.qpos)
        np.testing.assert_array_equal(fast.data.qvel, slow.data.qvel)
        assert fast.data.time == slow.data.time


def test_unwrap_from_is_numpys_unwrap_bit_for_bit():
    from nlmpc_mj.plants.mujoco_plant import unwrap_from

    rng = np.random.default_rng(1)
    cases = [np.zeros(0), np.array([3.0]), np.array([-0.0, 0.0])]
    for _ in range(300):
        raw = np.angle(np.exp(1j * np.cumsum(rng.normal(0.0, rng.choice([0.01, 0.5, 2.0]), rng.integers(1, 120)))))
        cases.append(raw)
    for raw in cases:
        for previous in (0.0, float(raw[0]) if len(raw) else 1.0, 7.5, -13.0, np.pi, -np.pi):
            expected = np.unwrap(np.concatenate([[previous], raw]))[1:]
            got = unwrap_from(previous, raw)
            assert got.tobytes() == expected.tobytes()


def test_step_time_counts_only_the_simulators_stepping():
    p = plant()
    assert p.step_time == 0.0
    drive(p, 0.3, 0.5, 0.2)
    after_rollout = p.step_time
    assert after_rollout > 0.0
    drive(p, 0.3, 0.5, 2 * p.timestep)  # two steps: the mj_step loop
    assert p.step_time > after_rollout


def test_a_fatal_physics_warning_ends_the_run_naming_the_first_in_order(monkeypatch):
    import mujoco

    p = plant()
    roll = p._roll

    def warned(steps):
        out = roll(steps)
        for warning in (mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS):
            p.data.warning[warning].number += 1  # as MuJoCo counts them during the steps
        return out

    monkeypatch.setattr(p, "_roll", warned)
    assert len(drive(p, 0.3, 0.0, 0.2)) == round(0.2 / p.timestep)  # every step is kept: the state itself is fine
    assert p.failure == "physics warning mjWARN_BADQPOS"


def test_a_non_finite_state_ends_the_run_at_the_last_finite_step():
    p = plant()
    drive(p, 0.3, 0.0, 0.02)
    p.data.qvel[0] = np.nan
    assert len(drive(p, 0.3, 0.0, 0.2)) == 0 and p.failure == "non-finite state"


def first_step_beyond(p, steps: int, quantity) -> int:
    """Step ``p``'s MjData one mj_step at a time: the 0-based index of the first step after which
    ``quantity(data)`` is true (independent of advance()'s vectorised detection)."""
    import mujoco

    for k in range(steps):
        mujoco.mj_step(p.model, p.data)
        if quantity(p.data):
            return k
    raise AssertionError(f"not within {steps} steps")


def pitch(data) -> float:
    """Chassis pitch [rad] from MuJoCo's own rotation matrix (Z-Y-X angles: R[2, 0] = -sin pitch)."""
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, data.qpos[3:7])
    return float(-np.arcsin(R[6]))


def test_a_centre_of_mass_ahead_of_the_axle_tips_the_robot_at_half_a_radian():
    """With the centre of mass 6.5 cm ahead of the axle nothing holds the nose up (the castor is behind, the
    chassis box does not collide): the robot pitches forward about the axle without lifting, and the run
    ends 'tipped' at the first step beyond TIP_LIMIT = 0.5 rad."""
    from nlmpc_mj.plants.mujoco_plant import LIFT_LIMIT, TIP_LIMIT

    assert TIP_LIMIT == 0.5
    forward = "plant.mismatch.com_offset=[0.1, 0.0]"
    p, twin = plant(forward), plant(forward)
    p.apply(np.zeros(2))
    steps = round(1.0 / p.timestep)
    poses = p.advance(steps)  # the rollout path
    k = first_step_beyond(twin, steps, lambda d: abs(pitch(d)) > TIP_LIMIT)
    assert p.failure == "tipped" and len(poses) == k + 1 and 0.04 < k * p.timestep < 0.4
    assert p.metrics()["tipped"] is True and p.metrics()["max_pitch"] > TIP_LIMIT
    again = plant(forward)  # the step before it is within the limit, and nothing lifted
    again.apply(np.zeros(2))
    for _ in range(k):
        again.advance(1)
    assert abs(pitch(again.data)) <= TIP_LIMIT and again.failure is None
    assert again.data.qpos[2] - NOMINAL.wheel_radius < LIFT_LIMIT


def test_an_upward_throw_leaves_the_floor_at_two_centimetres_on_the_ballistic_step():
    """1 m/s upwards from rest: z_k = z_0 + k h v - g h^2 k (k + 1) / 2 (semi-implicit Euler, contacts left at
    once). The chassis passes LIFT_LIMIT = 2 cm above its resting height (the wheel radius) on the first step
    after the continuous parabola does (22.5 ms: step 23 at the 1 ms default, 12 at 2 ms)."""
    from nlmpc_mj.plants.mujoco_plant import LIFT_LIMIT

    assert LIFT_LIMIT == 0.02
    p = plant()
    drive(p, 0.0, 0.0, 0.1)
    z0, h, g = float(p.data.qpos[2]), p.timestep, 9.81
    k = np.arange(1, 40)
    ballistic = z0 + k * h * 1.0 - g * h**2 * k * (k + 1) / 2
    expected = int(np.argmax(ballistic - NOMINAL.wheel_radius > LIFT_LIMIT)) + 1  # poses kept, the lifted one included
    rise = LIFT_LIMIT + NOMINAL.wheel_radius - z0  # [m], solved for t in 1.0 t - g t^2 / 2 = rise
    assert expected == math.ceil((1.0 - math.sqrt(1.0 - 2.0 * g * rise)) / g / h)
    p.data.qvel[2] = 1.0
    poses = p.advance(200)
    assert p.failure == "left the floor" and len(poses) == expected


def test_a_non_finite_state_mid_interval_keeps_the_steps_before_it(monkeypatch):
    """A NaN in the 37th of 100 states: the 36 finite poses are kept (equal to an undisturbed run's), the run
    fails 'non-finite state'."""
    p, twin = plant(), plant()
    roll = p._roll

    def poisoned(steps):
        out = roll(steps).copy()
        out[36:, 1] = np.nan  # y from step 36 on
        return out

    monkeypatch.setattr(p, "_roll", poisoned)
    poses = drive(p, 0.3, 0.5, 0.2)
    clean = drive(twin, 0.3, 0.5, 0.2)
    assert p.failure == "non-finite state" and len(poses) == 36
    np.testing.assert_array_equal(poses, clean[:36])


def test_a_bad_joint_position_is_a_badqpos_failure_and_the_state_is_not_reset():
    """A wheel angle beyond MuJoCo's 1e10 limit: mjWARN_BADQPOS ends the run. With auto-reset disabled the
    robot stays where it was (1, 2); with MuJoCo's default auto-reset it would jump back to the origin."""
    import mujoco

    autoreset = int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    for disabled in (True, False):
        p = plant(initial=(1.0, 2.0, 0.5))
        assert p.model.opt.disableflags & autoreset
        if not disabled:
            p.model.opt.disableflags &= ~autoreset
        drive(p, 0.0, 0.0, 0.1)
        p.data.qpos[7] = 1e11
        poses = drive(p, 0.0, 0.0, 0.04)
        assert p.failure == "physics warning mjWARN_BADQPOS"
        assert p.metrics()["physics_warnings"] == {"mjWARN_BADQPOS": 1}
        assert len(poses) == round(0.04 / p.timestep)  # the state stays finite and on the floor: every step kept
        if disabled:
            np.testing.assert_allclose(poses[-1], [1.0, 2.0, 0.5], atol=1e-4)
        else:
            np.testing.assert_allclose(poses[-1], [0.0, 0.0, 0.0], atol=1e-4)  # reset to qpos0


@pytest.mark.parametrize(
    ("inject", "warnings"),
    [
        (lambda d: d.qvel.__setitem__(6, 1e11), {"mjWARN_BADQVEL", "mjWARN_BADQACC"}),  # a wheel spun at 1e11 rad/s
        (lambda d: d.qfrc_applied.__setitem__(6, 1e12), {"mjWARN_BADQACC"}),  # 1e12 N m on a wheel
    ],
    ids=["BADQVEL", "BADQACC"],
)
def test_a_blow_up_ends_the_run_at_its_first_step(inject, warnings):
    """A velocity beyond 1e10 or an acceleration beyond it: MuJoCo warns, the state blows up within the step,
    and the run ends there (one pose kept), the warnings counted in the metrics. The reason is the warning
    (BADQACC comes first in MuJoCo's order), not the tilt or lift that the blown-up state also shows."""
    p = plant(initial=(1.0, 2.0, 0.5))
    drive(p, 0.0, 0.0, 0.1)
    inject(p.data)
    # One step, by mj_step (applied forces are not a rollout input). MuJoCo counts warnings per call: a second
    # step in the same call would add the BADQVEL of the velocity the BADQACC step left.
    poses = drive(p, 0.0, 0.0, p.timestep)
    assert p.failure == "physics warning mjWARN_BADQACC" and len(poses) == 1
    assert set(p.metrics()["physics_warnings"]) == warnings
