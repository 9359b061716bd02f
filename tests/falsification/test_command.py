"""The falsify command's work: outputs written only once every search has run; an interruption leaves nothing."""

import pytest

from nlmpc_mj.falsification import command
from nlmpc_mj.falsification.command import Settings, run_falsify


def test_an_interruption_after_a_counterexample_leaves_nothing_written(still, pool, tmp_path, monkeypatch):
    """The first controller is falsified and its counterexample recorded; the second's search is interrupted:
    no file (not the first's recording) and no folder is left."""
    searched = []
    real = command.falsify

    def interrupted(*args, **kwargs):
        searched.append(args[1])
        if len(searched) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(command, "falsify", interrupted)
    out = tmp_path / "out"
    settings = Settings("random", 40, 2, 4, ("still", "raises"))
    with pytest.raises(KeyboardInterrupt):
        run_falsify(still, settings, pool, out, "nlmpc-mj falsify")
    assert searched == ["still", "raises"] and not out.exists()


def test_outputs_are_written_when_every_search_has_run(still, pool, tmp_path):
    out = tmp_path / "out"
    reports = run_falsify(still, Settings("random", 40, 2, 4, ("still",)), pool, out, "nlmpc-mj falsify")
    assert reports[0].result.falsified and reports[0].replayed
    names = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    assert names == [
        "falsify.json",
        "falsify.md",
        "falsify.png",
        "still",
        "still/counterexample.rrd",
        "still/counterexample.toml",
        "still/nearest.toml",
    ]
