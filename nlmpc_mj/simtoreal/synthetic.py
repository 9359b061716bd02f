"""Synthetic robot logs: a perturbed MuJoCo robot driven open loop by a teleop-like or circular command
sequence, its pose and wheel angles sampled at the log's rate with Gaussian noise.

A log made here is what a real robot's would be if the robot were the MuJoCo model with the given mismatch:
the ground truth that replay and calibration are tested against (docs/sim_to_real.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from nlmpc_mj import robot
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP
from nlmpc_mj.config.schema import MismatchConfig
from nlmpc_mj.logs.log import RobotLog
from nlmpc_mj.robot import RobotDescription
from nlmpc_mj.simtoreal.openloop import compile_robot, drive

Drive = Literal["teleop", "circle"]
DRIVES: tuple[Drive, ...] = ("teleop", "circle")
SPEED_SHARE = 0.6
"""The largest forward speed commanded, as a share of the robot's top speed (speed_limit x wheel_radius)."""
TURN_SHARE = 0.3
"""The largest turn rate commanded, as a share of the turn rate at which a wheel reaches the speed limit
standing still (with SPEED_SHARE, the wheels stay within 90% of their limit)."""
LINEAR_ACCEL = 0.5
"""Rate limit of the forward-speed command [m/s^2]: a teleop's smoothed keys."""
ANGULAR_ACCEL = 2.0
"""Rate limit of the turn-rate command [rad/s^2]."""
PAUSE_SHARE = 0.2
"""Share of a teleop drive's segments that are pauses (zero command)."""
SEGMENT_SECONDS = (1.0, 4.0)
"""Range of a teleop segment's duration [s]."""
CIRCLE_RADIUS = 0.5
"""The circle drive's radius [m]."""


@dataclass(frozen=True)
class Synthetic:
    """What a synthetic log is made from.

    Attributes:
        robot: ``plant.robot``: a shipped robot's name or an MJCF path.
        mismatch: The generating robot's perturbation of the nominal one (``plant.mismatch`` keys).
        drive: "teleop" (piecewise commands with ramps and pauses, randomised by ``seed``) or "circle".
        duration: Length of the log [s].
        rate: Sample rate of commands and measurements [Hz].
        pose_noise: Standard deviations of the measured pose's noise [position m, heading rad].
        encoders: Whether the log has wheel angles.
        encoder_noise: Standard deviation of each measured wheel angle's noise [rad].
        seed: Seeds the teleop sequence and the noise.
        timestep: Physics step [s]; the plant's default (``plant.timestep``), so that a log made with the
            defaults replays on the default plant exactly.
    """

    robot: str = robot.DEFAULT_ROBOT
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    drive: Drive = "teleop"
    duration: float = 60.0
    rate: float = 20.0
    pose_noise: tuple[float, float] = (0.005, 0.01)
    encoders: bool = True
    encoder_noise: float = 0.001
    seed: int = 0
    timestep: float = DEFAULT_TIMESTEP


def command_limits(nominal: RobotDescription) -> tuple[float, float]:
    """The largest forward speed [m/s] and turn rate [rad/s] a synthetic drive commands."""
    top = nominal.speed_limit * nominal.wheel_radius
    return SPEED_SHARE * top, TURN_SHARE * top / (0.5 * nominal.track_width)


def commands(drive: Drive, t: np.ndarray, nominal: RobotDescription, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The commanded (u, w) at each sample time ``t`` [s], from rest, rate-limited (ramps)."""
    u_max, w_max = command_limits(nominal)
    if drive == "circle":
        u = 0.5 * u_max
        targets = np.tile([u, min(u / CIRCLE_RADIUS, w_max)], (len(t), 1))
    else:
        rng = np.random.default_rng(seed)
        targets = np.zeros((len(t), 2))
        start = 0.0
        while start < t[-1]:
            length = rng.uniform(*SEGMENT_SECONDS)
            pause = rng.random() < PAUSE_SHARE
            value = [0.0, 0.0] if pause else [rng.uniform(-0.3, 1.0) * u_max, rng.uniform(-1.0, 1.0) * w_max]
            targets[(t >= start) & (t < start + length)] = value
            start += length
    return _ramped(t, targets)


def _ramped(t: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's command moved towards its target by at most the rate limits, from zero."""
    out = np.zeros_like(targets)
    limit = np.array([LINEAR_ACCEL, ANGULAR_ACCEL])
    previous = np.zeros(2)
    dt = np.diff(t, prepend=t[0])
    for k, target in enumerate(targets):
        previous = previous + np.clip(target - previous, -limit * dt[k], limit * dt[k])
        out[k] = previous
    return out[:, 0], out[:, 1]


def generate(spec: Synthetic) -> RobotLog:
    """Simulate ``spec``'s robot from rest at the origin and sample a log of it, noisy as ``spec`` says."""
    bot = compile_robot(spec.robot, spec.mismatch, spec.timestep)
    n = round(spec.duration * spec.rate) + 1
    t = np.arange(n) / spec.rate
    u, w = commands(spec.drive, t, bot.nominal, spec.seed)
    truth = drive(bot, RobotLog("synthetic", t, u_cmd=u, w_cmd=w), np.zeros(3))
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 22]))
    sigma_p, sigma_h = spec.pose_noise
    pose = truth.pose + rng.normal(0.0, 1.0, (n, 3)) * [sigma_p, sigma_p, sigma_h]
    wheels = truth.wheel_angles + rng.normal(0.0, spec.encoder_noise, (n, 2)) if spec.encoders else None
    return RobotLog(
        source=f"synthetic {spec.drive} log of {spec.robot}",
        t=t,
        u_cmd=u,
        w_cmd=w,
        x=pose[:, 0],
        y=pose[:, 1],
        theta=pose[:, 2],
        left_angle=None if wheels is None else wheels[:, 0],
        right_angle=None if wheels is None else wheels[:, 1],
    )


def noiseless(spec: Synthetic) -> Synthetic:
    """``spec`` without pose or encoder noise."""
    return dataclasses.replace(spec, pose_noise=(0.0, 0.0), encoder_noise=0.0)


FORMATS = ("csv", "mcap", "bag")
"""What ``main`` writes: ``STEM.csv``, ``STEM.mcap`` (a bare MCAP, ROS 2 profile), ``STEM/`` (a ROS 2 bag folder,
MCAP storage)."""


def main(argv: list[str] | None = None) -> int:
    """``python -m nlmpc_mj.simtoreal.synthetic STEM [options]``: write a synthetic log; exit 2 on bad input."""
    import argparse
    import json
    import sys
    from pathlib import Path

    from nlmpc_mj.config.load import load_config
    from nlmpc_mj.errors import ConfigError, OutputError
    from nlmpc_mj.logs.write import write_csv, write_mcap

    parser = argparse.ArgumentParser(prog="python -m nlmpc_mj.simtoreal.synthetic", description=__doc__)
    parser.add_argument("stem", type=Path, help="output path without suffix: STEM.csv, STEM.mcap, STEM/ (a bag)")
    parser.add_argument("--robot", default=robot.DEFAULT_ROBOT, help="a shipped robot's name or an MJCF path")
    parser.add_argument("--drive", choices=DRIVES, default="teleop")
    parser.add_argument("--duration", type=float, default=60.0, help="[s] (default 60)")
    parser.add_argument("--rate", type=float, default=20.0, help="[Hz] (default 20)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pose-noise", type=float, nargs=2, default=(0.005, 0.01), metavar=("M", "RAD"))
    parser.add_argument("--encoder-noise", type=float, default=0.001, metavar="RAD")
    parser.add_argument("--no-encoders", action="store_true", help="leave the wheel angles out")
    parser.add_argument("--formats", default="csv,mcap", help=f"comma-separated, of {', '.join(FORMATS)}")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="the generating robot's plant.mismatch keys, e.g. plant.mismatch.track_width_scale=1.05",
    )
    args = parser.parse_args(argv)
    try:
        formats = [f.strip() for f in args.formats.split(",") if f.strip()]
        bad = [f for f in formats if f not in FORMATS]
        if bad or not formats:
            raise ConfigError("--formats", "", f"expected some of {', '.join(FORMATS)}, got {args.formats!r}")
        overrides = ['plant.type="mujoco"', f"plant.robot={json.dumps(args.robot)}", *args.overrides]
        cfg = load_config("synthetic", overrides, text="")
        spec = Synthetic(cfg.plant.robot, cfg.plant.mismatch, args.drive, args.duration, args.rate,
                         tuple(args.pose_noise), not args.no_encoders, args.encoder_noise, args.seed,
                         cfg.plant.timestep)  # fmt: skip
        log = generate(spec)
        stem = args.stem
        if "csv" in formats:
            write_csv(stem.with_suffix(".csv"), log)
        if "mcap" in formats:
            write_mcap(stem.with_suffix(".mcap"), log)
        if "bag" in formats:
            from nlmpc_mj.logs.write import write_bag

            write_bag(stem, log, "mcap")
    except (ConfigError, OutputError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {', '.join(formats)} of a {spec.duration:g} s {spec.drive} log of {args.robot} at {stem}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
