"""``nlmpc-mj view`` with the native viewer (nlmpc_mj/viewer/native.py): without a display it starts nothing and
says, in one line with exit status 1, how to serve the recording to a browser; a viewer that fails gets the same
hint after its own message."""

from __future__ import annotations

import subprocess

import pytest

from nlmpc_mj.cli import main
from nlmpc_mj.viewer import native


@pytest.fixture
def run_dir(tmp_path):
    """A run directory with a recording (its content is never read: no viewer starts in these tests)."""
    folder = tmp_path / "fig07"
    folder.mkdir()
    (folder / "recording.rrd").write_bytes(b"")
    return folder


@pytest.fixture
def no_display(monkeypatch):
    for name in native.DISPLAY_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(native.sys, "platform", "linux")


def _never(*args, **kwargs):
    raise AssertionError(f"a viewer was started: {args}")


def test_without_a_display_it_names_the_web_command_and_starts_nothing(run_dir, no_display, monkeypatch, capsys):
    monkeypatch.setattr(subprocess, "call", _never)
    monkeypatch.setattr(subprocess, "Popen", _never)
    assert main(["view", str(run_dir)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err]
    assert err.startswith("error: no display") and err.endswith(f"nlmpc-mj view {run_dir} --web")


def test_a_display_variable_is_enough():
    assert native.has_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    assert native.has_display({"DISPLAY": ":0"}, "linux")
    assert not native.has_display({"DISPLAY": ""}, "linux")
    assert not native.has_display({}, "linux")
    assert native.has_display({}, "darwin") and native.has_display({}, "win32")


def test_a_viewer_that_fails_gets_the_hint_after_its_own_message(run_dir, tmp_path, monkeypatch, capfd):
    fake = tmp_path / "rerun"
    fake.write_text("#!/bin/sh\necho 'Error: winit EventLoopError: no such display' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(native, "viewer_binary", lambda: str(fake))
    assert main(["view", str(run_dir / "recording.rrd")]) == 1
    lines = capfd.readouterr().err.strip().splitlines()
    assert lines[0] == "Error: winit EventLoopError: no such display"
    assert lines[1].startswith("error: the Rerun viewer failed (exit status 3")
    assert lines[1].endswith(f"nlmpc-mj view {run_dir / 'recording.rrd'} --web") and len(lines) == 2


def test_a_missing_viewer_binary_is_one_line(run_dir, monkeypatch, capsys):
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(native, "viewer_binary", lambda: None)
    assert main(["view", str(run_dir)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and "not installed" in err and err.endswith("--web")
