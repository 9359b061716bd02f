"""falsify.md: the nearest failure beside the one-key margins of a margin search, in range units."""

import json

import pytest
from test_nearest import DELAY

from nlmpc_mj.cli import main


def test_the_nearest_failure_of_one_key_lies_just_past_its_one_key_margin(tmp_path, capsys):
    """With one key, the joint margin is the one-key margin: falsify.md's offset is the margin search's bracket
    (from its margins.json) to within the resolution, and the one-key column is that margin over the range."""
    path = tmp_path / "delay.toml"
    path.write_text(DELAY)
    assert main(["margin", str(path), "--out", str(tmp_path / "m"), "--workers", "2"]) == 0
    (margin,) = json.loads((tmp_path / "m" / "margins.json").read_text())
    out = tmp_path / "f"
    args = ["--margins", str(tmp_path / "m" / "margins.json"), "--optimizer", "random", "--budget", "40"]
    assert main(["falsify", str(path), "--out", str(out), "--workers", "2", *args]) == 0
    text = (out / "falsify.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| `plant.mismatch.measurement_delay` |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    offset, one_key = float(cells[3]), float(cells[4])
    assert one_key == pytest.approx(margin["margin"] / 0.3, abs=5e-4)
    assert one_key < offset <= one_key + 0.01 / 0.3 + 0.01  # past the margin, within its resolution (and rounding)
    data = json.loads((out / "falsify.json").read_text())
    assert "--margins" in data["command"]
    assert f"| exp | yes | {data['controllers']['exp']['simulations']} |" in text


def test_a_file_that_is_not_a_margins_json_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "delay.toml"
    path.write_text(DELAY)
    bad = tmp_path / "bad.json"
    bad.write_text('{"not": "margins"}')
    assert main(["falsify", str(path), "--out", str(tmp_path / "f"), "--margins", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --margins") and "not a margins.json" in err and "\n" not in err
    assert not (tmp_path / "f").exists()
