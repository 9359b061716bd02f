"""The Rerun recording: read back, it holds what the run did (control- and plant-rate series, events, the
metrics document, the outcome, failure colours); interrupted runs leave valid recordings; and the headless
viewer shows the robot and the plots.

Viewer tests (marker ``viewer``) skip, with the reason, where the headless viewer cannot render: that is
decided once per session before them (tests/viewer_probe.py), not from a failing test's error. Each viewer
runs on a free port of its own, so two suites can run at once.
"""

import contextlib
import csv
import io
import itertools
import json
import math
import os
import re
import signal
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk
import viewer_probe

from nlmpc_mj import load_config, robot, run_experiment
from nlmpc_mj.config.resolve import DEFAULT_TIMESTEP
from nlmpc_mj.loggers.rerun_logger import RerunLogger, Sink, recording_id
from nlmpc_mj.outputs.files import write_outputs

ROOT = Path(__file__).resolve().parent.parent
MUJOCO = ROOT / "experiments" / "mujoco"
RERUN = viewer_probe.rerun_binary() or "rerun"
OK_COLOUR, FAILED_COLOUR = (40, 120, 240), (220, 110, 0)
"""The logger's prediction colours: blue for a successful solve, orange for a failed one."""
PATH_COLOUR = (200, 50, 200)
"""The driven path's colour: magenta."""


def read(path: Path) -> dict[str, list]:
    """Record batches of every chunk, by entity path."""
    out = defaultdict(list)
    for chunk in rerun.chunk.RrdReader(path).store().stream():
        out[chunk.entity_path].append(chunk.to_record_batch())
    return out


def scalars(batches, column: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time [s], value of one column) of a scalar series entity, sorted by time."""
    t, v = [], []
    for rb in batches:
        if "Scalars:scalars" not in rb.schema.names:
            continue
        t += [x.total_seconds() for x in rb.column("sim_time").to_pylist()]
        v += [x[column] for x in rb.column("Scalars:scalars").to_pylist()]
    order = np.argsort(t, kind="stable")
    return np.array(t)[order], np.array(v)[order]


def verify(path: Path) -> None:
    proc = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def column(batches, name: str) -> list:
    """(sim_time [s], value) of every row of one component, over the entity's chunks, sorted by time."""
    rows = []
    for rb in batches:
        if name in rb.schema.names and "sim_time" in rb.schema.names:
            times = [t.total_seconds() for t in rb.column("sim_time").to_pylist()]
            rows += list(zip(times, rb.column(name).to_pylist(), strict=True))
    return sorted(rows, key=lambda row: row[0])


def events(data) -> list[tuple[float, str, str]]:
    """The ``events`` text log: (sim_time [s], level, text) per entry, in time order."""
    rows = []
    for rb in data.get("/events", []):
        if "TextLog:text" in rb.schema.names:
            times = [t.total_seconds() for t in rb.column("sim_time").to_pylist()]
            levels = [level[0] for level in rb.column("TextLog:level").to_pylist()]
            texts = [text[0] for text in rb.column("TextLog:text").to_pylist()]
            rows += list(zip(times, levels, texts, strict=True))
    return sorted(rows, key=lambda row: row[0])


def recording_property(data, name: str) -> dict:
    """One recording property (``send_property``) as {field: value}."""
    (batch,) = data[f"/__properties/{name}"]
    row = batch.to_pylist()[0]
    return {k: v[0] for k, v in row.items() if not k.startswith("rerun.controls")}


def metrics_document(data) -> dict:
    """The JSON inside the ``metrics`` markdown document, NaN written as null like metrics.json."""
    (batch,) = data["/metrics"]
    assert batch.column("TextDocument:media_type").to_pylist() == [["text/markdown"]]
    text = batch.column("TextDocument:text").to_pylist()[0][0]
    assert text.startswith("# Metrics\n\n```json\n") and text.endswith("\n```\n"), text[:80]
    return _nan_to_none(json.loads(text.removeprefix("# Metrics\n\n```json\n").removesuffix("```\n")))


def _nan_to_none(value):
    if isinstance(value, dict):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_to_none(v) for v in value]
    return None if isinstance(value, float) and not math.isfinite(value) else value


def packed(rgb: tuple[int, int, int]) -> int:
    """An opaque colour as Rerun stores it: 0xRRGGBBAA."""
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """fig07 in MuJoCo (10 s, no failure), recorded to a file, with its metrics.json and trajectory.csv."""
    out = tmp_path_factory.mktemp("rec")
    cfg = load_config(MUJOCO / "fig07_exponential.toml")
    result = run_experiment(cfg, RerunLogger(Sink(save=out / "recording.rrd")))
    write_outputs(result, out, figure=False)
    return out, result


RUNAWAY = """
name = "runaway_pushed"
duration = 3.0
initial_state = [0.0, 0.0, 0.0]
initial_input = [0.0, 0.0]
[plant]
type = "mujoco"
[plant.mismatch]
push = {time = 2.0, force = [0.0, 5000.0], duration = 0.5}
[controller]
prediction_horizon = 5
terminal_constraint = true
[reference]
type = "velocity"
u_r = "5*(sign(t-1)+1)/2"
w_r = "0"
"""
"""A run that fails twice over: the reference runs away at 5 m/s after 1 s, so the terminal constraint
becomes infeasible a horizon (1 s) before that and solves fail from t = 0.6 s; then an absurd push at
t = 2 s throws the robot off the floor and the run ends as failed."""


@pytest.fixture(scope="module")
def failing(tmp_path_factory):
    out = tmp_path_factory.mktemp("failing")
    result = run_experiment(load_config("runaway_pushed.toml", text=RUNAWAY), RerunLogger(Sink(save=out / "r.rrd")))
    write_outputs(result, out, figure=False)
    return out, result


def display_stride(timestep: float) -> int:
    """Plant steps between two logged rows at RerunLogger's default 30 Hz, rounded to whole steps."""
    return round(1.0 / (30.0 * timestep))


@pytest.fixture(scope="session")
def can_render():
    """Skip (with what is missing and how to get it) unless the headless viewer renders on this machine; fail
    instead where NLMPC_MJ_REQUIRE_VIEWER is set (a machine that must run them)."""
    reason = viewer_probe.cannot_render()
    if reason is not None and os.environ.get("NLMPC_MJ_REQUIRE_VIEWER"):
        pytest.fail(f"NLMPC_MJ_REQUIRE_VIEWER is set, but {reason}")
    if reason is not None:
        pytest.skip(reason)


@pytest.fixture
def viewer(can_render):
    """A headless viewer of this test's own, on a free port; quit afterwards."""
    client = viewer_probe.spawn_viewer()
    yield client
    client.quit()


def test_expected_entities_exist(recorded):
    out, _ = recorded
    verify(out / "recording.rrd")
    entities = set(read(out / "recording.rrd"))
    for name in (
        "/xy/path",
        "/xy/prediction",
        "/xy/robot",
        "/xy/reference",
        "/xy/start",
        "/robot3d/bodies/chassis",
        "/robot3d/visual_geometries/chassis/castor_visual",
        "/robot3d/visual_geometries/left_wheel/left_wheel_visual",
        "/robot3d/visual_geometries/world/floor",
        "/timeseries/state",
        "/timeseries/error",
        "/timeseries/input/u/commanded",
        "/timeseries/input/u/achieved",
        "/timeseries/input/u/bound_upper",
        "/timeseries/input/w/bound_lower",
        "/timeseries/wheels",
        "/timeseries/solver",
        "/timeseries/physics",
        "/config",
        "/__properties/config",
    ):
        assert name in entities, name


def test_time_series_have_one_row_per_step_and_equal_trajectory_csv(recorded):
    out, result = recorded
    data = read(out / "recording.rrd")
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    csv_t = np.array([float(r["t"]) for r in rows])
    for entity, index, column in (
        ("state", 0, "x"),
        ("state", 1, "y"),
        ("state", 2, "theta"),
        ("state", 3, "x_ref"),
        ("state", 5, "theta_ref"),
        ("input/u/commanded", 0, "u"),
        ("input/w/commanded", 0, "w"),
        ("solver", 0, "solve_ms"),
    ):
        t, v = scalars(data[f"/timeseries/{entity}"], index)
        assert len(t) == result.metrics["steps"] == len(rows), entity
        np.testing.assert_allclose(t, csv_t, atol=1e-9)
        np.testing.assert_allclose(v, [float(r[column]) for r in rows], rtol=1e-6, atol=1e-9, err_msg=entity)


def test_prediction_at_a_step_equals_the_solver_output(recorded):
    out, result = recorded
    k = 7
    rb_rows = []
    for rb in read(out / "recording.rrd")["/xy/prediction"]:
        if "LineStrips3D:strips" in rb.schema.names:
            rb_rows += list(
                zip(rb.column("sim_time").to_pylist(), rb.column("LineStrips3D:strips").to_pylist(), strict=True)
            )
    by_time = {round(t.total_seconds(), 9): strips for t, strips in rb_rows}
    assert len(by_time) == result.metrics["steps"]
    strip = np.array(by_time[round(result.control.t[k], 9)][0])
    np.testing.assert_allclose(strip[:, :2], result.control.records[k].predicted_states[:, :2], atol=1e-6)


def test_the_path_is_sent_in_pieces_that_join_into_the_path_so_far(recorded):
    """xy/path has one row per control step: the piece driven since the previous step, starting at that step's
    last point. The pieces join into the whole path (the start, then every decimated plant sample, the pose
    arrows' origins), and the recording holds each point about once, not once per later step."""
    out, result = recorded
    data = read(out / "recording.rrd")
    pieces = [(t, np.array(strip[0])[:, :2]) for t, strip in column(data["/xy/path"], "LineStrips3D:strips")]
    assert [t for t, _ in pieces] == pytest.approx(result.control.t)
    for (_, before), (_, after) in itertools.pairwise(pieces):
        np.testing.assert_array_equal(after[0], before[-1])  # each piece starts where the last one ended
    joined = np.concatenate([pieces[0][1]] + [piece[1:] for _, piece in pieces[1:]])
    arrows = column(data["/xy/robot"], "Arrows3D:origins")
    last = result.control.t[-1]
    origins = np.array([o[0][:2] for t, o in arrows if t <= last + 1e-9])
    np.testing.assert_allclose(joined, np.vstack([result.config.initial_state[:2], origins]), atol=1e-6)
    assert sum(len(piece) for _, piece in pieces) == len(joined) + len(pieces) - 1


def test_the_3d_robot_starts_at_the_initial_state_and_the_follow_frame_tracks_it(recorded):
    """At t = 0 the chassis is at the experiment's initial state (not the model's reset pose at the origin);
    robot3d/follow, the 3D view's origin, is the chassis's x-y on the floor at t = 0 and at every sample."""
    out, result = recorded
    data = read(out / "recording.rrd")
    x0, y0, th0 = result.config.initial_state
    chassis = column(data["/robot3d/bodies/chassis"], "Transform3D:translation")
    rotation = column(data["/robot3d/bodies/chassis"], "Transform3D:quaternion")
    assert chassis[0][0] == 0.0 and rotation[0][0] == 0.0
    np.testing.assert_allclose(np.ravel(chassis[0][1])[:2], [x0, y0], atol=1e-6)
    qx, qy, qz, qw = np.ravel(rotation[0][1])
    assert 2 * math.atan2(qz, qw) == pytest.approx(th0, abs=1e-6) and abs(qx) + abs(qy) < 1e-9
    follow = column(data["/robot3d/follow"], "Transform3D:translation")
    np.testing.assert_allclose(np.ravel(follow[0][1]), [x0, y0, 0.0], atol=1e-6)
    bodies = {round(t, 9): np.ravel(v)[:2] for t, v in chassis[1:]}
    assert len(follow) == len(bodies) + 1
    for t, v in follow[1:]:
        np.testing.assert_allclose(np.ravel(v), [*bodies[round(t, 9)], 0.0], atol=1e-6)


def _contents(path: Path) -> dict[str, tuple]:
    """Per entity: its component columns, rows, static chunks and timelines; and the blueprint's size."""
    out: dict[str, list] = defaultdict(lambda: [set(), 0, 0, set()])
    reader = rerun.chunk.RrdReader(path)
    for chunk in reader.store().stream():
        entry = out[chunk.entity_path]
        entry[0] |= {n for n in chunk.to_record_batch().schema.names if ":" in n}
        entry[1] += chunk.num_rows
        entry[2] += int(chunk.is_static)
        entry[3] |= set(chunk.timeline_names) - {"log_time", "log_tick"}
    (blueprint,) = reader.blueprints()
    contents = {k: (frozenset(v[0]), v[1], v[2] > 0, frozenset(v[3])) for k, v in out.items()}
    contents["blueprint chunks"] = (len(list(reader.stream(store=blueprint))),)
    return contents


def test_the_first_and_the_later_recordings_in_a_process_hold_the_same(tmp_path, monkeypatch):
    """The first recording of a process logs its styles, model geometry and blueprint directly; the second
    makes them once as chunks, which later ones reuse. All three hold the same entities, components and rows,
    and a default blueprint."""
    from nlmpc_mj.loggers import rerun_logger

    monkeypatch.setattr(rerun_logger, "_STATIC", {})
    monkeypatch.setattr(rerun_logger, "_BLUEPRINTS", {})
    cfg = load_config(MUJOCO / "fig07_exponential.toml", ["duration=1.0"])
    paths = [tmp_path / f"run{i}.rrd" for i in range(3)]
    for path in paths:
        run_experiment(cfg, RerunLogger(Sink(save=path)))
    first, second, third = (_contents(p) for p in paths)
    assert first["/robot3d/visual_geometries/world/floor"][0] and first["/timeseries/wheels"][1] > 0
    assert first == second == third


def test_later_recordings_save_with_the_blueprint_made_once(tmp_path, monkeypatch):
    """From the second recording of a layout on, the blueprint made once (public API: a blueprint file read back)
    is saved through the one private path (_save_with_blueprint_chunks), which works on the pinned rerun-sdk:
    every recording then holds the same blueprint as the first, saved by the public call."""
    from nlmpc_mj.loggers import rerun_logger

    monkeypatch.setattr(rerun_logger, "_BLUEPRINTS", {})
    used: list[bool] = []
    private = rerun_logger._save_with_blueprint_chunks
    monkeypatch.setattr(rerun_logger, "_save_with_blueprint_chunks", lambda *a: used.append(private(*a)) or used[-1])
    cfg = load_config("paper/fig07_exponential", ["duration=0.4"])
    paths = [tmp_path / f"run{i}.rrd" for i in range(3)]
    for path in paths:
        run_experiment(cfg, RerunLogger(Sink(save=path)))
    assert len(used) == 2  # the recordings after the first save with the chunks made once (or the public call)
    blueprints = []
    for path in paths:
        reader = rerun.chunk.RrdReader(path)
        (store,) = reader.blueprints()
        blueprints.append(sorted((c.entity_path, c.num_rows) for c in reader.stream(store=store)))
    assert blueprints[1] == blueprints[2]  # the same chunks
    uuid = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")  # a container's or view's id
    first, later = ([(uuid.sub("*", e), n) for e, n in b] for b in blueprints[:2])
    assert len(first) > 20 and sorted(first) == sorted(later)


def test_line_strips_are_built_in_one_conversion_as_rerun_builds_them_one_by_one():
    """_strips (one Arrow list array from the points and the strips' lengths) equals rerun's own conversion of
    the strips given one by one."""
    import rerun as rr

    from nlmpc_mj.loggers.rerun_logger import _strips

    rng = np.random.default_rng(0)
    lengths = [3, 1, 5, 2]
    points = rng.normal(size=(sum(lengths), 3))
    pieces = np.split(points, np.cumsum(lengths)[:-1])
    want = rr.components.LineStrip3DBatch([p.astype(np.float32) for p in pieces]).as_arrow_array()
    got = _strips(points, lengths)
    assert got.type == want.type and got.to_pylist() == want.to_pylist()


def test_recording_id_and_properties_name_experiment_seed_and_trial(recorded):
    out, result = recorded
    data = read(out / "recording.rrd")
    props = data["/__properties/experiment"][0].to_pylist()[0]
    assert (props["name"], props["seed"], props["trial"]) in (
        (["mujoco_fig07_exponential"], [0], [0]),
        ("mujoco_fig07_exponential", 0, 0),
    )
    config = json.loads(data["/__properties/config"][0].to_pylist()[0]["json"][0])
    assert config["plant"]["type"] == "mujoco"
    assert recording_id(result.config, trial=3) == "mujoco_fig07_exponential-seed0-trial3"


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_run_leaves_a_valid_recording_and_its_metrics(tmp_path, sig):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "nlmpc_mj.cli",
            "run",
            str(MUJOCO / "fig11_tracking_exponential.toml"),
            "--set",
            "duration=3000.0",
            "--out",
            str(tmp_path),
            "--no-figure",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    rrd = tmp_path / "recording.rrd"
    try:
        # Interrupt once the recording holds some of the run, whatever the machine's speed.
        viewer_probe.wait_until(
            lambda: proc.poll() is not None or (rrd.exists() and rrd.stat().st_size >= 2_000_000),
            timeout=120,
            what="2 MB of recording",
            interval=0.05,
        )
        assert proc.poll() is None, "the run ended before it could be interrupted"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    verify(rrd)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    assert 0 < metrics["simulated_time"] < 3000.0
    data = read(rrd)
    t, _ = scalars(data["/timeseries/state"])
    assert len(t) == metrics["steps"]
    assert recording_property(data, "outcome")["status"] == "interrupted"
    last_t, level, text = events(data)[-1]
    assert (level, text) == ("WARN", "run interrupted") and last_t == pytest.approx(t[-1])


def test_unwritable_recording_path_fails_before_the_run(tmp_path):
    (tmp_path / "file").write_text("x")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "nlmpc_mj.cli",
            "run",
            "--save",
            str(tmp_path / "file" / "r.rrd"),
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stderr.startswith("error: ")
    assert "not a directory" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_no_rrd_writes_no_recording(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "nlmpc_mj.cli",
            "run",
            "paper/fig04_astolfi",
            "--no-rrd",
            "--no-figure",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "recording.rrd").exists() and (tmp_path / "metrics.json").exists()


def test_recording_does_not_change_the_run(recorded):
    _, logged = recorded
    plain = run_experiment(load_config(MUJOCO / "fig07_exponential.toml"))
    for key in ("integrated_error", "final_state", "settling_time", "wheel_slip", "command_tracking_rms"):
        assert plain.metrics[key] == logged.metrics[key], key


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


SERIES_VIEWS = {f"/timeseries/{v}" for v in ("state", "error", "input/u", "input/w", "solver", "wheels", "physics")}
ROBOT_VIEW = "/robot3d/follow"
"""The 3D view's origin: the frame that follows the robot."""


def _robot_mask(img: np.ndarray) -> np.ndarray:
    """The robot's pixels: its chassis material (0.2, 0.45, 0.8), shaded, is strongly blue (the floor's checks
    are a darker, greyer blue)."""
    return (img[:, :, 2] > 150) & (img[:, :, 2] - img[:, :, 0] > 80) & (img[:, :, 1] < 170)


def _counts(view_origin: str, img: np.ndarray) -> int:
    """Pixels of what a view must show: the robot (its chassis material (0.2, 0.45, 0.8), shaded: strongly
    blue), the driven path (magenta), or a plot's coloured lines."""
    if view_origin == ROBOT_VIEW:
        return int(_robot_mask(img).sum())
    if view_origin == "/xy":
        return int((np.abs(img - PATH_COLOUR).max(axis=2) <= 25).sum())
    return int(((img.max(axis=2) - img.min(axis=2)) > 80).sum())


def _loaded(viewer, end_ns: int):
    """The viewer's one recording once it has finished loading up to ``end_ns`` on sim_time, else None."""
    state = viewer.get_state()
    if state.loading or len(state.recordings) != 1:
        return None
    timelines = {tl.name: tl for tl in state.recordings[0].timelines}
    done = "sim_time" in timelines and timelines["sim_time"].end == end_ns
    return state if done else None


@pytest.mark.viewer
@pytest.mark.slow
def test_headless_viewer_shows_the_robot_and_the_plots(recorded, viewer, tmp_path):
    """At the end of the run (paused), each view's own screenshot shows what it is for: the robot in the 3D
    view, the magenta path in the top-down view, coloured lines in each of the seven time-series views."""
    out, result = recorded
    end = result.config.duration
    viewer.open(str(out / "recording.rrd"))
    viewer_probe.wait_until(lambda: _loaded(viewer, round(end * 1e9)), 60, "recording loaded")
    wanted = {"/xy": 200, ROBOT_VIEW: 200, **dict.fromkeys(SERIES_VIEWS, 300)}
    counts: dict[str, int] = {}
    problems: list[str] = []

    def visible() -> bool:
        """Screenshot each view until all show their content: the blueprint's views are laid out, and meshes
        and lines drawn, over the first frames (until then a view can be "not found")."""
        viewer.set_time("sim_time", duration=end, play_state="paused")
        views = {v.origin: v for v in viewer.get_state().views if v.view_class in ("3D", "TimeSeries")}
        problems[:] = [] if set(views) == set(wanted) else [f"views {sorted(views)}"]
        for origin, view in views.items():
            try:
                png = viewer.take_screenshot(view.view_id)
            except ConnectionError as exc:
                problems.append(f"{origin}: {str(exc).splitlines()[0]}")
                continue
            (tmp_path / f"view{origin.replace('/', '_')}.png").write_bytes(png)
            counts[origin] = _counts(origin, _pixels(png))
        return not problems and all(counts.get(o, 0) > n for o, n in wanted.items())

    try:
        viewer_probe.wait_until(visible, 90, "robot, path and plots on screen", interval=0.5)
    except TimeoutError:
        pytest.fail(f"pixels per view {counts}, wanted more than {wanted}; {problems}; screenshots in {tmp_path}")
    finally:  # the whole window, for a human to look at
        with contextlib.suppress(ConnectionError):
            (tmp_path / "shot.png").write_bytes(viewer.take_screenshot())


CAMERA_TIMES = (0.0, 0.5, 0.8, 1.2, 1.6, 2.0, 3.0, 5.0, 10.0)
"""When the 3D view is checked: the start, the transient (the robot backs up, turns and drives to the
setpoint: at 0.5 s and 1.2 s a camera that stood still had the robot at its bottom edge, then out of view),
and the rest."""
CAMERA_MARGIN = 0.1
"""The robot's pixels stay this fraction of the view's width and height away from its edges."""


@pytest.mark.viewer
@pytest.mark.slow
def test_the_3d_view_keeps_the_robot_in_view_through_the_run(recorded, viewer, tmp_path):
    """Scrubbing the default run (fig. 7 in MuJoCo) to times through the run, the 3D view's own screenshot
    shows the robot (its blue chassis, more than 500 pixels) with all its pixels inside the view, at least a
    tenth of the view's size from each edge, and its centre in the middle half of the view."""
    out, result = recorded
    viewer.open(str(out / "recording.rrd"))
    viewer_probe.wait_until(lambda: _loaded(viewer, round(result.config.duration * 1e9)), 60, "recording loaded")
    seen: dict[float, str] = {}

    def framed(t: float) -> bool:
        views = {v.origin: v for v in viewer.get_state().views}
        if ROBOT_VIEW not in views:
            seen[t] = f"no view {ROBOT_VIEW} in {sorted(views)}"
            return False
        try:
            png = viewer.take_screenshot(views[ROBOT_VIEW].view_id)
        except ConnectionError as exc:  # the first frames: the view is not laid out yet
            seen[t] = str(exc).splitlines()[0]
            return False
        (tmp_path / f"robot_t{t:04.1f}.png").write_bytes(png)
        mask = _robot_mask(_pixels(png))
        h, w = mask.shape
        ys, xs = np.nonzero(mask)
        if len(xs) <= 500:
            seen[t] = f"{len(xs)} robot pixels in {w}x{h}"
            return False
        box = (int(xs.min()), int(xs.max()), int(ys.min()), int(ys.max()))
        centre = (float(xs.mean()) / w, float(ys.mean()) / h)
        seen[t] = f"{len(xs)} robot pixels, x {box[:2]} y {box[2:]} of {w}x{h}, centre {centre[0]:.2f}, {centre[1]:.2f}"
        mx, my = CAMERA_MARGIN * w, CAMERA_MARGIN * h
        inside = box[0] >= mx and box[1] <= w - 1 - mx and box[2] >= my and box[3] <= h - 1 - my
        return inside and all(0.25 <= c <= 0.75 for c in centre)

    failed = []
    for t in CAMERA_TIMES:
        viewer.set_time("sim_time", duration=t, play_state="paused")
        try:  # the first screenshots can come before the meshes are drawn: retry a little
            viewer_probe.wait_until(lambda t=t: framed(t), 30 if t == CAMERA_TIMES[0] else 10, f"t={t}", 0.5)
        except TimeoutError:
            failed.append(f"t={t} s: {seen.get(t)}")
    assert not failed, f"robot not framed: {failed}; screenshots in {tmp_path}"


@pytest.mark.viewer
def test_connect_streams_the_run_and_its_blueprint_to_a_running_viewer(viewer, tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "nlmpc_mj.cli",
            "run",
            "paper/fig04_astolfi",
            "--set",
            "duration=2.0",
            "--no-figure",
            "--connect",
            viewer.url,
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    state = viewer_probe.wait_until(lambda: _loaded(viewer, 2_000_000_000), 30, "streamed run in the viewer")
    assert not (tmp_path / "recording.rrd").exists()  # streamed, not saved
    rec = state.recordings[0]
    assert rec.store_id.endswith("fig04_astolfi-seed0-trial0")
    assert {tl.name: (tl.start, tl.end) for tl in rec.timelines}["sim_time"] == (0, 2_000_000_000)
    assert {v.name for v in state.views} >= {"States x, y, theta and references", "Events"}


@pytest.mark.parametrize(
    "overrides",
    [["plant.mismatch.computation_delay=0.1"], ['controller.type="samson"', "duration=3.0"]],
    ids=["computation-delay", "feedback-law-at-physics-rate"],
)
def test_plant_rate_data_is_decimated_over_the_whole_run_and_consistent(tmp_path, overrides):
    cfg = load_config(MUJOCO / "fig07_exponential.toml", overrides)
    run_experiment(cfg, RerunLogger(Sink(save=tmp_path / "r.rrd")))
    data = read(tmp_path / "r.rrd")
    arrows = [rb for rb in data["/xy/robot"] if "Arrows3D:origins" in rb.schema.names]
    origins = np.array([o[0] for rb in arrows for o in rb.column("Arrows3D:origins").to_pylist()])
    bodies = [rb for rb in data["/robot3d/bodies/chassis"] if "sim_time" in rb.schema.names and rb.num_rows > 1]
    chassis = np.array(
        [
            t[0] if isinstance(t[0], list) else t
            for rb in bodies
            for t in rb.column("Transform3D:translation").to_pylist()
        ]
    )
    expected = int(cfg.duration / cfg.plant.timestep) // display_stride(cfg.plant.timestep)
    assert len(origins) == expected == len(chassis)
    np.testing.assert_allclose(origins[:, :2], chassis[:, :2], atol=1e-12)


def test_no_rrd_contradicting_save_is_an_error(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "nlmpc_mj.cli",
            "run",
            "--no-rrd",
            "--save",
            str(tmp_path / "x.rrd"),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "contradicts" in proc.stderr
    assert not (tmp_path / "o").exists() and not (tmp_path / "x.rrd").exists()


def test_plant_rate_series_are_decimated_to_the_display_rate_and_match_the_run(recorded):
    """Achieved inputs, wheel speeds and physics, logged every stride-th plant step (30 Hz rounded to whole steps:
    at the 1 ms default every 33rd step, 303 rows in 10 s, not 300), agree with the run's plant-rate trajectory,
    commands and metrics."""
    out, result = recorded
    cfg, data = result.config, read(out / "recording.rrd")
    h, every = cfg.plant.timestep, round(cfg.control_dt / cfg.plant.timestep)
    stride = display_stride(h)
    assert h == DEFAULT_TIMESTEP and stride > 1  # decimated: the plant steps faster than the display rate
    steps = np.arange(stride, round(cfg.duration / h) + 1, stride)  # the stride-th, 2 stride-th, ... step
    assert len(steps) == round(cfg.duration / h) // stride
    assert abs(len(steps) - cfg.duration * 30.0) <= 0.02 * cfg.duration * 30.0  # whole steps: within 2% of 30 Hz
    series = {}
    for entity, width in (("input/u/achieved", 1), ("input/w/achieved", 1), ("wheels", 4), ("physics", 4)):
        cols = [scalars(data[f"/timeseries/{entity}"], i) for i in range(width)]
        for t, _ in cols:
            np.testing.assert_allclose(t, steps * h, atol=1e-9, err_msg=entity)
        series[entity] = np.column_stack([v for _, v in cols])
    np.testing.assert_allclose(result.times[steps], steps * h, atol=1e-9)
    poses = result.poses
    # The pose arrow is the true pose at those steps, bit for bit.
    arrows = column(data["/xy/robot"], "Arrows3D:origins")
    np.testing.assert_allclose(np.array([o[0] for _, o in arrows])[:, :2], poses[steps, :2], rtol=0, atol=1e-6)
    # Achieved u, w: the chassis velocity at the step; MuJoCo's positions advance by h times it, so the
    # backward difference of the pose recovers it (w up to the small roll and pitch).
    d = (poses[steps] - poses[steps - 1]) / h
    forward = d[:, 0] * np.cos(poses[steps, 2]) + d[:, 1] * np.sin(poses[steps, 2])
    np.testing.assert_allclose(series["input/u/achieved"][:, 0], forward, atol=5e-3)
    np.testing.assert_allclose(series["input/w/achieved"][:, 0], d[:, 2], atol=2e-2)
    assert np.abs(series["input/u/achieved"]).max() > 1.0  # the robot drove: not a trivial match
    # Wheel targets: the wheel speeds of the command held over that step (its control sample).
    command = np.array(result.control.command)[(steps - 1) // every]
    left, right = robot.wheel_speeds(command[:, 0], command[:, 1])
    np.testing.assert_allclose(series["wheels"][:, [0, 2]], np.column_stack([left, right]), rtol=1e-12)
    # Physics: slip and tilt sampled from the same steps the metrics summarise.
    slip, roll, pitch = series["physics"][:, :2], series["physics"][:, 2], series["physics"][:, 3]
    metrics = result.metrics
    assert (slip >= 0).all() and slip.max() <= metrics["wheel_slip"]["max"] + 1e-12
    assert slip.mean() == pytest.approx(metrics["wheel_slip"]["mean"], rel=0.1)
    assert 0.5 * metrics["max_roll"] < np.abs(roll).max() <= metrics["max_roll"] + 1e-12
    assert 0.5 * metrics["max_pitch"] < np.abs(pitch).max() <= metrics["max_pitch"] + 1e-12


def test_metrics_document_and_outcome_of_a_completed_run_equal_metrics_json(recorded):
    out, result = recorded
    data = read(out / "recording.rrd")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics_document(data) == {k: v for k, v in metrics.items() if k not in ("config", "provenance")}
    assert recording_property(data, "outcome") == {
        "status": "completed",
        "integrated_error": metrics["integrated_error"],
    }
    # The provenance property is metrics.json's (a None, where there is no git checkout, is left out).
    assert recording_property(data, "provenance") == {k: v for k, v in metrics["provenance"].items() if v is not None}
    assert metrics["integrated_error"] == result.metrics["integrated_error"] > 0.1
    assert "/events" not in data  # nothing went wrong, so nothing was logged as an event


def test_a_failing_run_logs_each_failure_as_an_event_and_its_outcome(failing):
    out, result = failing
    data = read(out / "r.rrd")
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["status"], metrics["steps"], metrics["solver_failures"]) == ("failed", 11, 8)
    assert metrics["failure_reason"] in ("tipped", "left the floor")
    records = zip(result.control.t, result.control.records, strict=True)
    failed = [(t, rec.status) for t, rec in records if not rec.success]
    assert [t for t, _ in failed] == pytest.approx([0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0])
    expected = [(t, "WARN", f"solver failure at t={t:.3f} s: {status}") for t, status in failed]
    expected.append((metrics["simulated_time"], "ERROR", f"plant failed: {metrics['failure_reason']}"))
    got = events(data)
    assert [(level, text) for _, level, text in got] == [(level, text) for _, level, text in expected]
    np.testing.assert_allclose([t for t, _, _ in got], [t for t, _, _ in expected], atol=1e-9)
    # The push throws the robot off the floor within its first 0.1 s. When is not converged in the step (it is
    # the contact's response to an absurd force, and moves with the step), so the series are checked against the
    # steps the plant ran, not against a time.
    h = result.config.plant.timestep
    ran = round(metrics["simulated_time"] / h)
    assert 2.0 < metrics["simulated_time"] <= 2.1 and len(result.times) == ran + 1
    # Plant-rate series stop with the plant: every stride-th of the steps run, none after the failure.
    stride = display_stride(h)
    for entity in ("wheels", "physics", "input/u/achieved"):
        t, _ = scalars(data[f"/timeseries/{entity}"])
        np.testing.assert_allclose(t, stride * h * np.arange(1, ran // stride + 1), atol=1e-9, err_msg=entity)
    assert metrics_document(data) == {k: v for k, v in metrics.items() if k not in ("config", "provenance")}
    assert recording_property(data, "outcome") == {"status": "failed", "integrated_error": metrics["integrated_error"]}


def test_failed_solves_are_drawn_in_the_failure_colour(failing):
    """Each prediction strip is blue where its solve succeeded and orange where it failed."""
    out, result = failing
    colours = column(read(out / "r.rrd")["/xy/prediction"], "LineStrips3D:colors")
    assert [t for t, _ in colours] == pytest.approx(result.control.t)
    want = [packed(OK_COLOUR if rec.success else FAILED_COLOUR) for rec in result.control.records]
    assert [c[0] for _, c in colours] == want
    assert want.count(packed(OK_COLOUR)) == 3 and want.count(packed(FAILED_COLOUR)) == 8


def test_the_outcome_of_a_run_with_no_error_says_zero(tmp_path):
    """Astolfi's law started at its setpoint never moves: the integrated error is exactly 0."""
    cfg = load_config(ROOT / "experiments" / "paper" / "fig04_astolfi.toml", ["initial_state=[0.0, 0.0, 0.0]"])
    result = run_experiment(cfg, RerunLogger(Sink(save=tmp_path / "r.rrd")))
    assert result.metrics["integrated_error"] == 0.0
    assert recording_property(read(tmp_path / "r.rrd"), "outcome")["integrated_error"] == 0.0


def _luminance(rgb) -> float:
    """WCAG 2.1's relative luminance of an sRGB colour (0-255 per channel)."""
    c = np.asarray(rgb[:3], dtype=float) / 255
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(linear @ [0.2126, 0.7152, 0.0722])


def _contrast(a, b) -> float:
    """WCAG 2.1's contrast ratio of two colours, from 1 to 21."""
    la, lb = sorted((_luminance(a), _luminance(b)))
    return (lb + 0.05) / (la + 0.05)


DARK_BACKGROUND, LIGHT_BACKGROUND = (13, 13, 13), (255, 255, 255)
"""A view's background in Rerun's dark theme (the native viewer's) and light theme (the web viewer's default), as
their screenshots show them (docs/recordings.md)."""


def test_every_colour_drawn_reads_on_both_themes(recorded, failing):
    """Every colour the recordings give a top-down entity or a series line, read back (not the MuJoCo model's own
    materials), has a contrast of at least 3:1, WCAG 2.1's minimum for graphics (SC 1.4.11), against both
    themes' view backgrounds; the old white path had 1.05:1 on the light one."""
    assert _contrast((240, 240, 240), LIGHT_BACKGROUND) < 1.2 and _contrast((0, 0, 0), (255, 255, 255)) == 21
    colours: dict[tuple[int, ...], set[str]] = defaultdict(set)
    for data in (read(recorded[0] / "recording.rrd"), read(failing[0] / "r.rrd")):
        for entity, batches in data.items():
            if entity.startswith("/robot3d"):
                continue
            for rb in batches:
                for name in rb.schema.names:
                    if name.endswith(":colors"):
                        for row in rb.column(name).to_pylist():
                            for packed_colour in row or []:
                                colours[tuple(packed_colour.to_bytes(4, "big"))].add(entity)
    assert len(colours) >= 10  # path, reference, robot, start, predictions both ways, series, bounds
    assert packed(PATH_COLOUR).to_bytes(4, "big") in {bytes(c) for c in colours}
    for rgba, entities in colours.items():
        for background in (DARK_BACKGROUND, LIGHT_BACKGROUND):
            ratio = _contrast(rgba, background)
            assert ratio >= 3.0, f"{rgba} of {sorted(entities)}: contrast {ratio:.2f} against {background}"


def test_the_estimates_are_recorded(tmp_path):
    """A run with an estimator: the measured and estimated poses and the estimated parameter, read back from
    the recording, are the run's own per-sample values."""
    cfg = load_config(
        "paper/fig11_tracking_exponential",
        [
            "duration=2.0",
            'estimator.type="ekf"',
            'estimator.estimate=["track_width_scale"]',
            "plant.mismatch.sensor_noise_std=[0.01, 0.01, 0.02]",
        ],
    )
    path = tmp_path / "r.rrd"
    result = run_experiment(cfg, RerunLogger(Sink(save=path)))
    verify(path)
    found = read(path)
    est = result.control.estimates
    for col, expected in ((0, [m[0] for m in result.control.measured]), (4, [e.state[1] for e in est])):
        t, v = scalars(found["/timeseries/estimate"], col)
        assert t == pytest.approx(result.control.t) and v == pytest.approx(expected, abs=1e-12)
    t, v = scalars(found["/timeseries/parameters"], 0)
    assert v == pytest.approx([e.parameters["track_width_scale"] for e in est], abs=1e-12)
