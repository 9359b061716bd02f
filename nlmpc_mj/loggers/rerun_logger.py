"""Recording a run to Rerun: the only module that imports rerun.

Layout of the recording (timeline ``sim_time``):

- ``xy/*``: the top-down view: ``reference`` (circle or setpoint), ``path`` (driven so far), ``prediction``
  (each NLMPC solve's predicted path), ``robot`` (pose arrow), ``start``.
- ``robot3d/*``: the MuJoCo robot from its compiled model (rerun-loader-mjcf), and the floor.
- ``timeseries/state/*``, ``timeseries/error/*``, ``timeseries/input/*``, ``timeseries/wheels/*``,
  ``timeseries/solver/*``, ``timeseries/physics/*``: scalars. Control-rate series have one row per
  control step and equal trajectory.csv; plant series are decimated to the display rate.
- ``events``: solver failures, physics failures and interruptions as text-log entries.
- ``config``: the resolved config (TOML-like JSON) as a text document, and the recording's properties.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from nlmpc_mj.config.load import config_to_dict
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.controllers.base import SolveRecord
from nlmpc_mj.plants.base import Plant
from nlmpc_mj.references import Reference, Setpoint
from nlmpc_mj.result import Metrics

if TYPE_CHECKING:
    from rerun_loader_mjcf import MJCFLogger

TIMELINE = "sim_time"
FLUSH_EVERY = 200
"""Control steps between batched sends of the control-rate time series."""
SERIES = {
    "state": ["x [m]", "y [m]", "theta [rad]", "x_ref", "y_ref", "theta_ref"],
    "error": ["position error [m]", "heading error [rad]"],
    "input/u/commanded": ["u commanded"],
    "input/w/commanded": ["w commanded"],
    "input/u/achieved": ["u achieved"],
    "input/w/achieved": ["w achieved"],
    "solver": ["solve time [ms]", "iterations", "cost"],
    "wheels": ["left target", "left actual", "right target", "right actual"],
    "physics": ["slip left [m/s]", "slip right [m/s]", "roll [rad]", "pitch [rad]"],
}
"""Each time-series entity and the names of its columns (one scalar per column, in this order)."""
_LEVELS = {
    "info": rr.TextLogLevel.INFO,
    "warn": rr.TextLogLevel.WARN,
    "error": rr.TextLogLevel.ERROR,
    "critical": rr.TextLogLevel.CRITICAL,
}


@dataclass(frozen=True)
class Sink:
    """Where a recording goes: a file, a newly spawned viewer, or a running viewer (gRPC URL)."""

    save: Path | None = None
    spawn: bool = False
    connect: str | None = None


def recording_id(cfg: ExperimentConfig, trial: int = 0) -> str:
    """The recording id that tells experiment, seed and trial apart (for merged sweeps)."""
    return f"{cfg.name}-seed{cfg.seed}-trial{trial}"


class RerunLogger:
    """Logs a run to Rerun, batching time series and decimating plant data to a display rate.

    Args:
        sink: Where to send the recording.
        display_rate: Rate in [Hz] of simulated time for poses and plant series (default 30).
        trial: Trial index within a sweep, part of the recording id.
    """

    def __init__(self, sink: Sink, display_rate: float = 30.0, trial: int = 0) -> None:
        self.sink = sink
        self.display_rate = display_rate
        self.trial = trial
        self.rec: rr.RecordingStream | None = None
        """The recording, from ``begin`` on."""
        self._control: dict[str, list[Any]] = {}
        """"t": the control times [s]; every other key: that entity's rows (lists of its column values)."""
        self._path: list[np.ndarray] = []
        self._plant_rows: list[dict[str, np.ndarray]] = []
        self._predictions: list[tuple[float, np.ndarray, bool]] = []
        self._path_ends: list[tuple[float, int]] = []
        self._mjcf: MJCFLogger | None = None

    # -- set-up -------------------------------------------------------------------------------
    def begin(self, cfg: ExperimentConfig, reference: Reference, plant: Plant) -> None:
        rec = rr.RecordingStream("nlmpc-mj", recording_id=recording_id(cfg, self.trial))
        if self.sink.save is not None:
            rec.save(self.sink.save, default_blueprint=blueprint(cfg, reference))
        elif self.sink.spawn:
            rec.spawn(default_blueprint=blueprint(cfg, reference))
        elif self.sink.connect is not None:
            rec.connect_grpc(self.sink.connect, default_blueprint=blueprint(cfg, reference))
        self.rec = rec
        self.stride = max(1, round(1.0 / (self.display_rate * plant.timestep)))
        plant.keep_snapshots = True
        rec.send_recording_name(f"{cfg.name} (seed {cfg.seed}, trial {self.trial})")
        resolved = config_to_dict(cfg)
        rec.send_property("experiment", rr.AnyValues(name=cfg.name, seed=cfg.seed, trial=self.trial))
        rec.send_property("config", rr.AnyValues(json=json.dumps(resolved)))
        rec.log("config", rr.TextDocument(_config_markdown(resolved), media_type=rr.MediaType.MARKDOWN), static=True)
        self._log_reference(cfg, reference)
        self._log_bounds(cfg)
        for entity, names in SERIES.items():
            colours = [[255, 127, 14]] if entity.endswith("commanded") else _palette(len(names))
            rec.log(f"timeseries/{entity}", rr.SeriesLines(names=names, colors=colours), static=True)
        rec.log("xy/robot", rr.Arrows3D.from_fields(colors=[255, 200, 40], radii=0.006), static=True)
        rec.log("xy/path", rr.LineStrips3D.from_fields(colors=[240, 240, 240], radii=0.003), static=True)
        rec.log("xy/prediction", rr.LineStrips3D.from_fields(radii=0.003), static=True)
        rec.log("xy/prediction_points", rr.Points3D.from_fields(colors=[80, 160, 255], radii=0.006), static=True)
        rec.set_time(TIMELINE, duration=0.0)
        start = plant.pose()
        rec.log(
            "xy/start",
            rr.Points3D([_lift(start[:2])], radii=0.012, colors=[60, 200, 90], labels=["start"]),
            static=True,
        )
        self._path = [start[:2]]
        model = plant.model
        if model is not None:
            from rerun_loader_mjcf import MJCFLogger

            self._mjcf = MJCFLogger(model, entity_path_prefix="robot3d")
            self._mjcf.log_model(recording=rec)
            self._bodies = [self._mjcf.paths.body_path(model.body(i).name or f"body_{i}") for i in range(model.nbody)]

    def _stream(self) -> rr.RecordingStream:
        """The recording ``begin`` opened."""
        if self.rec is None:
            raise RuntimeError("RerunLogger: no recording (begin() did not complete)")
        return self.rec

    def _log_reference(self, cfg: ExperimentConfig, reference: Reference) -> None:
        rec = self._stream()
        if isinstance(reference, Setpoint):
            x, y, th = reference.pose
            rec.log(
                "xy/reference",
                rr.Points3D([[x, y, 0.0]], radii=0.012, colors=[230, 70, 70], labels=["setpoint"]),
                static=True,
            )
            rec.log(
                "xy/reference_heading",
                rr.Arrows3D(
                    origins=[[x, y, 0.0]],
                    vectors=[[0.1 * np.cos(th), 0.1 * np.sin(th), 0]],
                    colors=[230, 70, 70],
                    radii=0.004,
                ),
                static=True,
            )
            return
        t = np.linspace(0.0, cfg.duration, max(200, int(cfg.duration * 50)))
        rec.log(
            "xy/reference",
            rr.LineStrips3D(
                [_lift(reference.state(t)[:, :2])], colors=[230, 70, 70], radii=0.003, labels=["reference"]
            ),
            static=True,
        )

    def _log_bounds(self, cfg: ExperimentConfig) -> None:
        """Input bounds as two-point series from t = 0 to the end, drawn as horizontal lines."""
        ends = rr.TimeColumn(TIMELINE, duration=[0.0, cfg.duration])
        ctrl = cfg.controller
        rec = self._stream()
        for name, (lo, hi) in (("u", ctrl.u_bounds), ("w", ctrl.w_bounds)):
            for side, value in (("lower", lo), ("upper", hi)):
                rec.log(
                    f"timeseries/input/{name}/bound_{side}",
                    rr.SeriesLines(colors=[120, 120, 120], names=f"{name} {side} bound"),
                    static=True,
                )
                rec.send_columns(
                    f"timeseries/input/{name}/bound_{side}",
                    indexes=[ends],
                    columns=rr.Scalars.columns(scalars=[value, value]),
                )

    # -- per step ---------------------------------------------------------------------------------
    def control(
        self, t: float, pose: np.ndarray, command: np.ndarray, ref: np.ndarray, record: SolveRecord | None
    ) -> None:
        c = self._control
        c.setdefault("t", []).append(t)
        c.setdefault("state", []).append([pose[0], pose[1], pose[2], ref[0], ref[1], ref[2]])
        c.setdefault("error", []).append([float(np.hypot(pose[0] - ref[0], pose[1] - ref[1])), pose[2] - ref[2]])
        c.setdefault("input/u/commanded", []).append([command[0]])
        c.setdefault("input/w/commanded", []).append([command[1]])
        if record is not None:
            c.setdefault("solver", []).append([1e3 * record.solve_time, float(record.iterations), record.cost])
        if record is not None:
            self._predictions.append((t, _lift(record.predicted_states[:, :2], 0.002), record.success))
        self._path_ends.append((t, len(self._path)))
        if len(c["t"]) % FLUSH_EVERY == 0:
            self._flush_control()

    def interval(self, times: np.ndarray, poses: np.ndarray, plant: Plant) -> None:
        if not len(times):
            return
        snap = plant.snapshot(self.stride)
        index = snap.pop("index")
        index = index[index < len(times)]  # a failed interval returns fewer poses than it stepped
        if not len(index):
            return
        p = poses[index]
        self._path.extend(p[:, :2])
        rows = {"t": times[index], "pose": p}
        rows.update({k: v[: len(index)] for k, v in snap.items()})
        self._plant_rows.append(rows)
        self._plant = plant

    def _flush_plant(self) -> None:
        """Send the buffered plant-rate rows: one send_columns per entity per flush."""
        if not self._plant_rows:
            return
        cat = {k: np.concatenate([r[k] for r in self._plant_rows]) for k in self._plant_rows[0]}
        self._plant_rows = []
        cat.update(self._plant.telemetry({k: v for k, v in cat.items() if k not in ("t", "pose")}))
        col = [rr.TimeColumn(TIMELINE, duration=cat["t"])]
        send = self._stream().send_columns
        p = cat["pose"]
        heading = 0.1 * np.column_stack([np.cos(p[:, 2]), np.sin(p[:, 2]), np.zeros(len(p))])
        send("xy/robot", indexes=col, columns=rr.Arrows3D.columns(origins=_lift(p[:, :2], 0.003), vectors=heading))
        series = {}
        if "achieved" in cat:
            series.update({"input/u/achieved": cat["achieved"][:, :1], "input/w/achieved": cat["achieved"][:, 1:]})
        if "wheel_speed" in cat:
            series["wheels"] = np.column_stack(
                [
                    cat["wheel_target"][:, 0],
                    cat["wheel_speed"][:, 0],
                    cat["wheel_target"][:, 1],
                    cat["wheel_speed"][:, 1],
                ]
            )
            series["physics"] = np.column_stack([cat["slip"], cat["roll"], cat["pitch"]])
        for key, values in series.items():
            send(f"timeseries/{key}", indexes=col, columns=rr.Scalars.columns(scalars=values))
        if self._mjcf is not None and "body_pos" in cat:
            quat = cat["body_quat"][:, :, [1, 2, 3, 0]]  # MuJoCo w x y z -> Rerun x y z w
            for b, path in enumerate(self._bodies):
                send(
                    path,
                    indexes=col,
                    columns=rr.Transform3D.columns(translation=cat["body_pos"][:, b], quaternion=quat[:, b]),
                )

    def event(self, t: float, level: str, text: str) -> None:
        rec = self._stream()
        rec.set_time(TIMELINE, duration=t)
        rec.log("events", rr.TextLog(text, level=_LEVELS.get(level, rr.TextLogLevel.INFO)))

    def end(self, metrics: Metrics) -> None:
        if self.rec is None:
            return
        self._flush_control()
        summary = {k: v for k, v in metrics.items() if k != "config"}
        self.rec.log(
            "metrics", rr.TextDocument(_metrics_markdown(summary), media_type=rr.MediaType.MARKDOWN), static=True
        )
        error = metrics.get("integrated_error")
        self.rec.send_property(
            "outcome",
            rr.AnyValues(status=str(metrics.get("status")), integrated_error=np.nan if error is None else float(error)),
        )
        self.rec.flush()
        self.rec.disconnect()

    def _flush_control(self) -> None:
        c = self._control
        if c.get("t"):
            col = [rr.TimeColumn(TIMELINE, duration=c["t"])]
            send = self._stream().send_columns
            for key, rows in c.items():
                if key != "t":
                    send(
                        f"timeseries/{key}",
                        indexes=col,
                        columns=rr.Scalars.columns(scalars=np.asarray(rows, dtype=float)),
                    )
            self._control = {}
        self._flush_plant()
        self._flush_paths()

    def _flush_paths(self) -> None:
        """Predictions and the path so far, one row per control step, in one send_columns each."""
        send = self._stream().send_columns
        if self._predictions:
            times = [t for t, _, _ in self._predictions]
            strips = [p for _, p, _ in self._predictions]
            colours = [[80, 160, 255] if ok else [255, 150, 40] for _, _, ok in self._predictions]
            col = [rr.TimeColumn(TIMELINE, duration=times)]
            ones = [1] * len(strips)
            send(
                "xy/prediction",
                indexes=col,
                columns=rr.LineStrips3D.columns(strips=strips, colors=colours).partition(ones),
            )
            send(
                "xy/prediction_points",
                indexes=col,
                columns=rr.Points3D.columns(positions=np.concatenate(strips)).partition([len(p) for p in strips]),
            )
            self._predictions = []
        if self._path_ends:
            path = _lift(np.array(self._path), 0.001)
            col = [rr.TimeColumn(TIMELINE, duration=[t for t, _ in self._path_ends])]
            strips = [path[:n] for _, n in self._path_ends]
            send("xy/path", indexes=col, columns=rr.LineStrips3D.columns(strips=strips).partition([1] * len(strips)))
            self._path_ends = []


def blueprint(cfg: ExperimentConfig, reference: Reference | None = None) -> rrb.Blueprint:
    """The default layout: top-down and 3D views on the left, time series on the right."""
    centre, size = _scene_extent(cfg, reference)
    top = rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=[centre[0], centre[1] - 0.01, 1.6 * size + 0.3],
        look_target=[centre[0], centre[1], 0.0],
        eye_up=[0.0, 1.0, 0.0],
    )
    spatial = [
        rrb.Spatial3DView(
            origin="xy",
            name="Top-down x-y: path (white), reference (red), prediction (blue), robot",
            eye_controls=top,
            line_grid=rrb.LineGrid3D(spacing=0.1),
        )
    ]
    if cfg.plant.type == "mujoco":
        follow = rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=[-0.6, -0.6, 0.45],
            look_target=[0, 0, 0],
            tracking_entity="robot3d/bodies/chassis",
        )
        spatial.append(rrb.Spatial3DView(origin="robot3d", name="Robot (MuJoCo), camera follows", eye_controls=follow))
    series = [
        rrb.TimeSeriesView(origin="timeseries/state", name="States x, y, theta and references"),
        rrb.TimeSeriesView(origin="timeseries/error", name="Errors: position [m], heading [rad]"),
        rrb.TimeSeriesView(origin="timeseries/input/u", name="u [m/s]: commanded, achieved, bounds"),
        rrb.TimeSeriesView(origin="timeseries/input/w", name="w [rad/s]: commanded, achieved, bounds"),
    ]
    if cfg.controller.is_mpc:
        series.append(rrb.TimeSeriesView(origin="timeseries/solver", name="Solver: solve ms, iterations, cost"))
    if cfg.plant.type == "mujoco":
        series.append(rrb.TimeSeriesView(origin="timeseries/wheels", name="Wheel speeds [rad/s]: target, actual"))
        series.append(rrb.TimeSeriesView(origin="timeseries/physics", name="Slip [m/s], roll and pitch [rad]"))
    side = rrb.Tabs(
        rrb.TextLogView(origin="events", name="Events"),
        rrb.TextDocumentView(origin="config", name="Config"),
        rrb.TextDocumentView(origin="metrics", name="Metrics"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*spatial, side, row_shares=[3] * len(spatial) + [1]),
            rrb.Vertical(*series),
            column_shares=[1, 1],
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=True,
    )


def _scene_extent(cfg: ExperimentConfig, reference: Reference | None) -> tuple[np.ndarray, float]:
    """Centre and half-size in [m] of the start, the reference and a margin."""
    points = [np.array(cfg.initial_state[:2])]
    if reference is not None:
        points.append(reference.state(np.linspace(0.0, cfg.duration, 200))[:, :2])
    pts = np.vstack(points)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, float(max(hi - lo) / 2 + 0.3)


def _palette(n: int) -> list[list[int]]:
    base = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [140, 190, 255], [255, 190, 120], [150, 220, 150]]
    return [base[i % len(base)] for i in range(n)]


def _lift(xy: np.ndarray, z: float = 0.0) -> np.ndarray:
    """x-y points (N, 2) or (2,) at height z."""
    xy = np.asarray(xy, dtype=float)
    return np.concatenate([xy, np.full((*xy.shape[:-1], 1), z)], axis=-1)


def _config_markdown(resolved: dict) -> str:
    return "# Resolved config\n\n```json\n" + json.dumps(resolved, indent=2) + "\n```\n"


def _metrics_markdown(metrics: dict) -> str:
    return "# Metrics\n\n```json\n" + json.dumps(metrics, indent=2, default=str) + "\n```\n"
