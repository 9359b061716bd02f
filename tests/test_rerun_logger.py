"""The Rerun recording: read back, it holds what the run did; interrupted runs leave valid recordings;
and the headless viewer shows the robot and the plots."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.loggers.rerun_logger import RerunLogger, Sink, recording_id

ROOT = Path(__file__).resolve().parent.parent
MUJOCO = ROOT / "experiments" / "mujoco"
RERUN = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")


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


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    cfg = load_config(MUJOCO / "fig07_exponential.toml")
    result = run_experiment(cfg, RerunLogger(Sink(save=out / "recording.rrd")))
    from nlmpc_mj.outputs.files import write_outputs

    write_outputs(result, out, figure=False)
    return out, result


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
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    rrd = tmp_path / "recording.rrd"
    # Interrupt once the recording holds some of the run, whatever the machine's speed: the path so far is
    # logged whole at every sample, so the file (and its verification) grows with the square of the run.
    deadline = time.monotonic() + 60
    while (not rrd.exists() or rrd.stat().st_size < 2_000_000) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    verify(rrd)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    assert 0 < metrics["simulated_time"] < 3000.0
    t, _ = scalars(read(rrd)["/timeseries/state"])
    assert len(t) == metrics["steps"]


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


def _viewer_or_skip():
    from rerun.experimental import ViewerClient

    env_path = str(Path(sys.executable).parent)
    os.environ["PATH"] = env_path + os.pathsep + os.environ.get("PATH", "")
    try:
        return ViewerClient.spawn(headless=True, port=9891)
    except Exception as exc:  # no Vulkan adapter: the only reason to skip
        if "adapter" in str(exc).lower() or "vulkan" in str(exc).lower():
            pytest.skip(f"no Vulkan adapter for the headless viewer: {exc}")
        raise


def test_headless_viewer_shows_the_robot_and_the_plots(recorded, tmp_path):
    out, _ = recorded
    viewer = _viewer_or_skip()
    try:
        viewer.open(str(out / "recording.rrd"))
        time.sleep(5)
        shot = tmp_path / "shot.png"
        viewer.save_screenshot(str(shot))
    finally:
        viewer.quit()
    import matplotlib.image

    img = (matplotlib.image.imread(shot)[:, :, :3] * 255).astype(int)
    h, w, _ = img.shape
    left, right = img[:, : w // 2], img[:, w // 2 :]
    # The robot's chassis material (0.2, 0.45, 0.8) is shaded, so look for strongly blue pixels in the
    # lower-left 3D view, and for the path (white) and the plots' coloured lines.
    robot = left[h // 2 :]
    blue = (robot[:, :, 2] > 150) & (robot[:, :, 2] - robot[:, :, 0] > 80) & (robot[:, :, 1] < 170)
    assert blue.sum() > 200, "no robot pixels in the 3D view"
    path = left[: h // 2]
    assert ((path > 220).all(axis=2)).sum() > 200, "no path pixels in the top-down view"
    colourful = (right.max(axis=2) - right.min(axis=2)) > 80
    assert colourful.sum() > 2000, "no plotted lines in the time-series panels"


def test_recording_does_not_change_the_run(recorded):
    _, logged = recorded
    plain = run_experiment(load_config(MUJOCO / "fig07_exponential.toml"))
    for key in ("integrated_error", "final_state", "settling_time", "wheel_slip", "command_tracking_rms"):
        assert plain.metrics[key] == logged.metrics[key], key


def test_connect_streams_the_run_and_its_blueprint_to_a_running_viewer(tmp_path):
    viewer = _viewer_or_skip()
    try:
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
                "rerun+http://127.0.0.1:9891/proxy",
                "--out",
                str(tmp_path),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        state = None
        for _ in range(50):
            state = viewer.get_state()
            if state.recordings and state.recordings[0].timelines:
                break
            time.sleep(0.2)
    finally:
        viewer.quit()
    assert not (tmp_path / "recording.rrd").exists()  # streamed, not saved
    rec = state.recordings[0]
    assert rec.store_id.endswith("fig04_astolfi-seed0-trial0")
    assert rec.timelines[0].name == "sim_time" and rec.timelines[0].end == 2_000_000_000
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
    expected = int(cfg.duration / cfg.plant.timestep) // 17  # 30 Hz at 2 ms: every 17th step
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
