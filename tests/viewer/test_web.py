"""``nlmpc-mj view --web``: one HTTP port serves a recording to Rerun's web viewer (nlmpc_mj/viewer/web.py), bad
input is a one-line error with exit status 2, Ctrl-C stops it cleanly, and in a real browser (Debian's
chromium driven by Playwright) the page draws the recording's layout: the plots, the robot and the path, in
colours that read on the web viewer's light theme.

The browser test (marker ``viewer``) skips, with the reason, where chromium or playwright is missing or cannot
start; with NLMPC_MJ_REQUIRE_VIEWER=1 (CI) it fails instead.
"""

from __future__ import annotations

import contextlib
import gzip
import http.client
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from queue import Empty, Queue

import pytest
import viewer_probe
from pngs import colour_pixels, decode

from nlmpc_mj.loggers.rerun_logger import COLOURS, PALETTE

VIEWPORT = {"width": 1600, "height": 900}
"""The browser window in CSS pixels (one screenshot pixel each)."""


def _cli(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "nlmpc_mj.cli", *args], text=True, **kwargs)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A short MuJoCo run (fig. 7, 2 s) made through the CLI, with its recording.rrd."""
    out = tmp_path_factory.mktemp("run")
    proc = _cli("run", "mujoco/fig07_exponential", "--set", "duration=2", "--no-figure", "--out", str(out))
    assert proc.wait(timeout=300) == 0
    assert (out / "recording.rrd").stat().st_size > 10_000
    return out


@contextlib.contextmanager
def serving(path: Path):
    """``nlmpc-mj view --web PATH --port 0`` running: yields (process, port, the lines it printed)."""
    proc = _cli("view", "--web", str(path), "--port", "0", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        lines: list[str] = []
        queue: Queue[str] = Queue()
        threading.Thread(target=lambda: [queue.put(line) for line in proc.stdout], daemon=True).start()
        while not any(line.startswith("Ctrl-C") for line in lines):
            try:
                line = queue.get(timeout=60)
            except Empty:
                pytest.fail(f"view --web printed {lines} and then nothing for 60 s (status {proc.poll()})")
            lines.append(line.rstrip("\n"))
        match = re.search(r"Open http://localhost:(\d+)/ in a browser", lines[0])
        assert match, lines
        yield proc, int(match.group(1)), lines
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def _get(port: int, path: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection("localhost", port, timeout=60)
    try:
        conn.request("GET", path, headers=headers or {})
        reply = conn.getresponse()
        return reply.status, {k.lower(): v for k, v in reply.getheaders()}, reply.read()
    finally:
        conn.close()


def test_one_port_serves_the_viewer_and_the_recording_and_ctrl_c_stops_it(run_dir):
    """``/`` redirects to the viewer page with the recording's URL on the same port; the recording comes back
    byte for byte, the viewer's page and its WebAssembly (magic number ``\\0asm``, version 1) through the same
    port, gzipped to less than half where the client accepts it; the printed ssh line forwards that port;
    SIGINT ends it with status 0 and no traceback."""
    with serving(run_dir) as (proc, port, lines):
        assert lines[1].startswith(f"From another machine, forward the port first: ssh -L {port}:localhost:{port} ")
        status, headers, _ = _get(port, "/")
        assert status == 302
        assert headers["location"] == f"/?url=http%3A%2F%2Flocalhost%3A{port}%2Frecording.rrd"
        status, headers, _ = _get(port, "/?theme=dark")
        assert status == 302 and headers["location"].endswith("%2Frecording.rrd&theme=dark")
        status, headers, body = _get(port, "/recording.rrd")
        assert status == 200 and body == (run_dir / "recording.rrd").read_bytes()
        status, headers, page = _get(port, f"/?url=http%3A%2F%2Flocalhost%3A{port}%2Frecording.rrd")
        assert status == 200 and headers["content-type"].startswith("text/html") and b"re_viewer.js" in page
        status, headers, wasm = _get(port, "/re_viewer_bg.wasm")
        assert status == 200 and wasm[:8] == b"\0asm\x01\0\0\0" and int(headers["content-length"]) == len(wasm)
        status, headers, packed = _get(port, "/re_viewer_bg.wasm", {"Accept-Encoding": "gzip, deflate"})
        assert status == 200 and headers["content-encoding"] == "gzip" and gzip.decompress(packed) == wasm
        assert len(packed) < 0.5 * len(wasm)  # what an ssh tunnel carries
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0 and "Traceback" not in err and err.strip() == "stopped", err


def _error(*args: str) -> str:
    proc = _cli("view", *args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


def test_bad_input_is_a_one_line_error(run_dir, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _error("--web", str(tmp_path / "nope.rrd")) == f"error: {tmp_path / 'nope.rrd'}: no such recording"
    assert "no recording.rrd in this directory" in _error("--web", str(empty))
    assert "--port: 70000 is out of range: a TCP port is 1 to 65535" in _error("--web", str(run_dir), "--port", "70000")
    assert "--port: 'abc' is not a port number" in _error("--web", str(run_dir), "--port", "abc")
    assert "--port: needs --web" in _error(str(run_dir), "--port", "9090")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:  # another server's port, on all interfaces
        taken.bind(("", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert f"--port: {port} is in use" in _error("--web", str(run_dir), "--port", str(port))


@pytest.fixture(scope="session")
def can_browse():
    """Skip (with what is missing and how to get it) unless Playwright drives the system's chromium here; fail
    instead where NLMPC_MJ_REQUIRE_VIEWER is set."""
    reason = viewer_probe.cannot_browse()
    if reason is not None and os.environ.get("NLMPC_MJ_REQUIRE_VIEWER"):
        pytest.fail(f"NLMPC_MJ_REQUIRE_VIEWER is set, but {reason}")
    if reason is not None:
        pytest.skip(reason)


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def _counts(png: bytes) -> dict[str, int]:
    """What the page shows, by the default layout's regions (fractions of the window): pixels within 25/255 of
    the path's, the reference's and the series' colours, and the robot's chassis (its material (0.2, 0.45,
    0.8), shaded: strongly blue), each where its view is."""
    image = decode(png)
    h, w = image.shape[:2]
    top_down = image[int(0.05 * h) : int(0.43 * h), : w // 2]
    robot = image[int(0.45 * h) : int(0.83 * h), : w // 2]
    series = image[int(0.05 * h) : int(0.97 * h), w // 2 :]
    rgb = robot[..., :3]
    chassis = (rgb[..., 2] > 150 / 255) & (rgb[..., 2] - rgb[..., 0] > 80 / 255) & (rgb[..., 1] < 170 / 255)
    tol = 25 / 255
    return {
        "path": colour_pixels(top_down, _hex(COLOURS["path"]), tol),
        "reference": colour_pixels(top_down, _hex(COLOURS["reference"]), tol),
        "robot": int(chassis.sum()),
        "plots": sum(colour_pixels(series, _hex(c), tol) for c in PALETTE[:4]),
    }


DRAWN = {"reference": 20, "robot": 500, "plots": 1500}
"""More pixels than these: the layout is drawn (the loading screen has none of the first two and about a hundred
of the plots' blue, in a link)."""
PATH_DRAWN = 150
"""More path pixels than this: the path is drawn. The viewer plays the recording from t = 0 and draws the path so
far: the first leg, from the start to where the robot turns, is past this by t = 1.2 s (about 190 pixels)."""


@pytest.mark.viewer
@pytest.mark.slow
def test_the_browser_draws_the_plots_the_robot_and_the_path(run_dir, can_browse, tmp_path):
    """Chromium opens the printed URL. While the viewer's request for the recording is held, the page is the
    loading screen; once it goes through, within 180 s the page shows the reference and the path in the top-down
    view, the robot in the 3D view and the series' lines, none of which the loading screen has. The window's
    background is the light theme's white."""
    from playwright.sync_api import sync_playwright

    with serving(run_dir) as (_, port, _), sync_playwright() as p:
        browser = viewer_probe.launch_browser(p)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            held: list = []  # the viewer's request for the recording, held until the loading screen is taken
            page.route("**/recording.rrd", held.append)
            start = time.monotonic()
            page.goto(f"http://localhost:{port}/")
            while not held and time.monotonic() - start < 120:
                page.wait_for_timeout(100)  # Playwright hands over the request while it waits
            assert held, "the viewer did not ask for the recording within 120 s"
            page.wait_for_timeout(1000)
            loading = page.screenshot()
            (tmp_path / "loading.png").write_bytes(loading)
            hold = time.monotonic()
            held[0].continue_()
            start += time.monotonic() - hold  # the times below leave the hold out
            seen: dict[str, float] = {}
            counts: dict[str, int] = {}

            def drawn() -> bool:
                png = page.screenshot()
                (tmp_path / "page.png").write_bytes(png)
                counts.update(_counts(png))
                if all(counts[k] > n for k, n in DRAWN.items()):
                    seen.setdefault("layout", time.monotonic() - start)
                if "layout" in seen and counts["path"] > PATH_DRAWN:
                    seen["path"] = time.monotonic() - start
                return "path" in seen

            try:
                viewer_probe.wait_until(drawn, 180, "plots, robot and path in the browser", interval=1.0)
            except TimeoutError:
                pytest.fail(f"pixels {counts}, wanted more than {DRAWN}, path {PATH_DRAWN}; screenshots in {tmp_path}")
        finally:
            browser.close()
    before = _counts(loading)
    assert all(before[k] <= n for k, n in DRAWN.items()) and before["path"] <= PATH_DRAWN, before
    image = decode((tmp_path / "page.png").read_bytes())
    assert colour_pixels(image, "#ffffff", 1 / 255) > 0.5 * image.shape[0] * image.shape[1]  # the light theme
    print(f"layout drawn after {seen['layout']:.1f} s, the path after {seen['path']:.1f} s: {counts}")
