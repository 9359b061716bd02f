"""docs/config.md: the generator's current output, documenting every field of every options class."""

import dataclasses
import sys
import typing

import pytest
from paths import ROOT

from nlmpc_mj.config import docs as reference
from nlmpc_mj.config.options import OPTION_CLASSES
from nlmpc_mj.config.schema import ESTIMATOR_CLASSES, ControllerConfig, ExperimentConfig

DOCS = ROOT / "docs" / "config.md"


def _rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("| `")]


def _row(text: str, key: str, doc: str = "") -> str:
    """The first table row of ``key`` whose meaning contains ``doc``."""
    matches = [r for r in _rows(text) if r.startswith(f"| `{key}` |") and doc.replace("|", "\\|") in r]
    assert matches, f"no row for {key!r} with {doc!r}"
    return matches[0]


def _all_fields(cls: type, prefix: str = "") -> list[tuple[str, dataclasses.Field, bool]]:
    """(dotted key, field, holds a nested table) for every field of every dataclass under ``cls``."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        key = f"{prefix}{f.name}"
        if key == "controller":  # one options class per controller: each field of each
            every = [(k, g, n) for c in OPTION_CLASSES for k, g, n in _all_fields(c, "controller.")]
            out += [e for e in every if "(see controller.type)" not in e[1].metadata["doc"]]  # a class's own name
            continue
        if key == "estimator":  # one options class per estimator: the table, and each field of each
            out.append((key, f, True))
            every = [e for c in ESTIMATOR_CLASSES for e in _all_fields(c, "estimator.")]
            out += [e for e in every if "(see estimator.type)" not in e[1].metadata["doc"]]  # a class's own name
            continue
        args = typing.get_args(hints[f.name]) or (hints[f.name],)
        tables = [a for a in args if dataclasses.is_dataclass(a)]
        out.append((key, f, bool(tables)))
        for table in tables:
            out += _all_fields(table, key + ".")
    return out


def test_committed_reference_is_current():
    assert DOCS.read_text(encoding="utf-8") == reference.render(), (
        f"docs/config.md is out of date with nlmpc_mj/config/schema.py; regenerate it with: {reference.COMMAND}"
    )


def test_every_field_appears_with_its_doc():
    text = reference.render()
    fields = _all_fields(ExperimentConfig)
    assert len(fields) > 50
    for key, f, nested in fields:
        doc = " ".join(f.metadata.get("doc", "").split())
        if nested:
            # a table: a heading of its own, its doc in the text under it
            assert f"## `[{key}]" in text, key
            assert doc.replace("|", "\\|") in text, key
        else:
            _row(text, key, doc)


def test_spot_check_u_bounds_default_and_unit():
    row = _row(reference.render(), "controller.u_bounds")
    cells = [c.strip() for c in row.strip("|").split(" | ")]
    assert cells[0] == "`controller.u_bounds`"
    assert cells[1] == "[float, float]"
    assert cells[2] == "`[-2.0, 2.0]`"  # (-2.0, 2.0) as TOML writes it
    assert "[m/s]" in cells[4]
    default = {f.name: f.default for f in dataclasses.fields(ControllerConfig)}["u_bounds"]
    assert default == (-2.0, 2.0)


def test_variants_nested_and_optional_tables():
    text = reference.render()
    assert '## `[reference] with type = "circle"`' in text
    assert "`reference.radius` | float | `0.2` | > 0 |" in text
    assert "## `[plant.mismatch.push]`" in text and "Optional: absent unless given." in text
    assert "`plant.mismatch.floor_slope`" in _row(text, "plant.mismatch.floor_slope", "[deg]")
    assert "`1.0` | 3x3: a number (times I)" in _row(text, "controller.Q")


def test_cli_prints_or_writes(tmp_path, capsys):
    assert reference.main([]) == 0
    assert capsys.readouterr().out == reference.render()
    out = tmp_path / "config.md"
    assert reference.main(["--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == reference.render()


def test_sweep_file_keys_are_documented_where_the_reference_links():
    from nlmpc_mj.robustness.spec import TOP_KEYS

    assert "(robustness.md#sweep-files)" in reference.render()
    page = (DOCS.parent / "robustness.md").read_text(encoding="utf-8")
    section = page.split("## Sweep files", 1)[1].split("\n## ", 1)[0]
    missing = [k for k in sorted(TOP_KEYS) if f"`{k}`" not in section and f"`[{k}]`" not in section]
    assert not missing, f"docs/robustness.md, Sweep files, does not document {missing}"


def test_the_derived_input_bounds_are_documented():
    """docs/plugins.md's example reads config.controller.input_lower and input_upper: they are on the page."""
    text = reference.render()
    assert "(u_bounds[0], w_bounds[0])" in _row(text, "controller.input_lower")
    assert "(u_bounds[1], w_bounds[1])" in _row(text, "controller.input_upper")


def test_samsons_gains_are_samsons_and_a_linearised_qp_solver_defaults_to_qrqp():
    text = reference.render()
    samson = text.split('## `[controller] with type = "samson"`', 1)[1].split("\n## ", 1)[0]
    assert "`controller.k1` | float | `1.0` | > 0" in samson and "`controller.k2`" in samson
    linearised = text.split('## `[controller] with type = "linearised"`', 1)[1].split("\n## ", 1)[0]
    assert '`controller.qp_solver` | "daqp" \\| "qrqp" | `"qrqp"`' in linearised


@pytest.fixture
def typed_plugin(tmp_path, monkeypatch):
    """A plug-in module with a Params dataclass (with units and a constraint) and one read from its signature."""
    (tmp_path / "typed.py").write_text(
        "from dataclasses import dataclass, field\nfrom nlmpc_mj.config.options import doc\n\n"
        "class Declared:\n    @dataclass(frozen=True)\n    class Params:\n"
        "        gain: float = field(default=2.0, metadata=doc('Gain in [1/s].', positive=True))\n"
        "        steps: int = 3\n\n    def __init__(self, config, reference, **params):\n        pass\n\n"
        "def from_signature(config, reference, k_rho: float = 1.0, name='a', *, flag=False, **rest):\n    pass\n"
    )
    monkeypatch.chdir(tmp_path)
    yield
    sys.modules.pop("typed", None)


def test_a_plugins_params_are_rendered_from_its_params_or_its_signature(typed_plugin):
    text = reference.render(["typed:Declared", "typed:from_signature"])
    assert "| `controller.params.gain` | float | `2.0` | > 0 | Gain in [1/s]. |" in text
    assert "| `controller.params.steps` | integer | `3` |  |  |" in text
    assert "| `controller.params.k_rho` | float | `1.0` |  |  |" in text
    assert "| `controller.params.flag` | boolean | `false` |  |  |" in text
    assert "Other keys are passed on unchecked (**kwargs)." in text
    assert text.startswith(reference.render())  # the plug-ins come after the committed page's sections


def test_the_estimators_keys_appear_per_type():
    """[estimator]: the shared keys once, then each type's own (the MHE's horizon under mhe only)."""
    text = reference.render()
    parts = {
        title: body.split("\n## ", 1)[0]
        for title, body in (chunk.split("\n", 1) for chunk in text.split("\n## `")[1:])
        if title.startswith("[estimator]")
    }
    assert list(parts) == ["[estimator]`", '[estimator] with type = "ekf"`', '[estimator] with type = "mhe"`']
    shared, ekf, mhe = parts.values()
    assert "`estimator.measurement_std`" in shared and "`estimator.horizon`" not in shared
    assert "| `" not in ekf  # the EKF adds no key
    assert _rows(mhe) == [_row(text, "estimator.horizon")]
    assert "| integer | `10` | >= 1 |" in _row(text, "estimator.horizon")
    assert "a registered estimator name |" in _row(text, "estimator.type")  # no module:attr form
