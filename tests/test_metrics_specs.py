"""nlmpc_mj.metrics.METRICS, the one list of metrics.json's entries: the result's types, a real run's
metrics.json, the sweep's columns and docs/outputs.md's table all follow it."""

import json

import pytest
from paths import ROOT

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.metrics import CSV_COLUMNS, METRICS, column, csv_cells, metrics_table
from nlmpc_mj.plants.base import PlantMetrics
from nlmpc_mj.result import Metrics, RunMetrics


def names(source):
    return {m.name for m in METRICS if m.source == source}


def keys(typed):
    return set(typed.__required_keys__ | typed.__optional_keys__)


def test_the_result_types_have_the_listed_keys_by_source():
    assert keys(RunMetrics) == names("run")
    assert keys(PlantMetrics) == names("plant")
    assert keys(Metrics) - keys(RunMetrics) - keys(PlantMetrics) == names("loop")
    assert len({m.name for m in METRICS}) == len(METRICS) and len(set(CSV_COLUMNS)) == len(CSV_COLUMNS)


def test_a_kinematic_runs_metrics_json_has_the_listed_entries_and_its_cells():
    cfg = load_config("paper/fig04_astolfi", ["duration=1.0"])
    metrics = run_experiment(cfg).metrics
    own = set(metrics) - names("plant")
    assert own == names("run") | names("loop") - {"estimation", "requirements"}  # no estimator, no requirements
    assert set(metrics) & names("plant") == {"robot"}  # the kinematic plant measures nothing else
    cells = csv_cells(metrics)
    assert list(cells) == list(CSV_COLUMNS)
    assert (cells["max_abs_u"], cells["max_abs_w"]) == tuple(metrics["max_abs_input"])
    assert cells["physics_time"] == metrics["time_split"]["physics"]
    assert cells["steps"] == round(1.0 / cfg.control_dt) and cells["tipped"] is False
    assert json.loads(cells["solver_warning_counts"]) == metrics["warnings"]["solver"]


def test_docs_outputs_md_holds_the_table():
    text = (ROOT / "docs" / "outputs.md").read_text()
    assert metrics_table() in text, "docs/outputs.md's table is out of date: paste nlmpc_mj.metrics.metrics_table()"


def test_a_name_that_is_not_a_column_is_refused_where_it_is_read():
    assert column("integrated_error") == "integrated_error"
    with pytest.raises(KeyError, match=r"'final_state' is not a results\.csv metric column"):
        column("final_state")
