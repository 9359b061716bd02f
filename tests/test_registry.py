"""Registries: shipped names, names registered at run time, installed packages' entry points, module:attr."""

import sys

import pytest

from nlmpc_mj import CONTROLLERS, PLANTS, REFERENCES, load_config
from nlmpc_mj.config.schema import FEEDBACK_TYPES, MPC_TYPES, REFERENCE_TYPES
from nlmpc_mj.registry import PluginError, Registry, load_attr


def test_the_shipped_names_are_the_schemas():
    assert CONTROLLERS.shipped() == [*MPC_TYPES, *FEEDBACK_TYPES]
    assert REFERENCES.shipped() == list(REFERENCE_TYPES)
    assert PLANTS.shipped() == ["kinematic", "mujoco"]


def test_each_shipped_entry_names_its_options_class():
    """A registry entry is a factory and its config class: [controller] (or [plant], [reference]) is read into it."""
    from nlmpc_mj.config.schema import (
        AstolfiConfig,
        ControllerConfig,
        LinearisedConfig,
        PlantConfig,
        SamsonConfig,
    )

    classes = {name: CONTROLLERS.entry(name).config_class for name in CONTROLLERS.shipped()}
    assert classes == {
        "nlmpc": ControllerConfig,
        "linearised": LinearisedConfig,
        "samson": SamsonConfig,
        "astolfi": AstolfiConfig,
    }
    assert {n: REFERENCES.entry(n).config_class for n in REFERENCES.shipped()} == REFERENCE_TYPES
    assert {PLANTS.entry(n).config_class for n in PLANTS.shipped()} == {PlantConfig}
    assert type(load_config("paper/fig04_astolfi").controller) is AstolfiConfig


def test_a_name_registered_with_its_own_options_class_is_read_into_it(tmp_path):
    """A controller registered at run time with config_class: its keys are [controller]'s, checked by the
    converter, and the factory gets them typed (no params)."""
    from dataclasses import dataclass, field

    from nlmpc_mj.config.options import ControllerOptions, doc
    from nlmpc_mj.errors import ConfigError
    from nlmpc_mj.loop import build_controller

    @dataclass(frozen=True)
    class StillOptions(ControllerOptions):
        gain: float = field(default=1.0, metadata=doc("A gain.", positive=True))

    class Still:
        def __init__(self, cfg, reference):
            self.dt, self.gain = cfg.controller.dt, cfg.controller.gain

        def compute(self, t, state):
            return [0.0, 0.0], None

    CONTROLLERS.register("still_for_test", Still, "stands still", config_class=StillOptions)
    try:
        text = '[controller]\ntype = "still_for_test"\ngain = 3.0\n'
        cfg = load_config("s.toml", text=text)
        assert type(cfg.controller) is StillOptions and cfg.controller.dt == 0.2  # not a feedback law: 0.2 s
        assert build_controller(cfg)[1].gain == 3.0
        with pytest.raises(ConfigError, match=r"--set controller\.gain=-1\.0: must be > 0, got -1\.0"):
            load_config("s.toml", ["controller.gain=-1.0"], text=text)
        # the one registration is all it takes for docs/config.md to list its key, with its constraint
        from nlmpc_mj.config.docs import render

        page = render()
        row = next(line for line in page.splitlines() if "`controller.gain`" in line)
        assert "A gain." in row and "> 0" in row and "1.0" in row
    finally:
        CONTROLLERS._entries.pop("still_for_test")


def test_an_unknown_name_lists_the_valid_ones():
    with pytest.raises(
        PluginError, match=r"unknown type 'mpc'; valid: nlmpc, linearised, samson, astolfi, or module:attr"
    ):
        CONTROLLERS.entry("mpc")


def test_a_registry_without_a_group_has_shipped_names_only(tmp_path):
    """As the estimators': no module:attr form in its errors, and a module:attr is not imported."""
    (tmp_path / "stray_estimator.py").write_text("raise SystemExit('imported')\n")
    registry: Registry = Registry("thing.type", None)
    registry.register("one", lambda: 1, shipped=True)
    assert registry.valid() == "one"
    with pytest.raises(PluginError, match=r"^unknown type 'stray_estimator:make'; valid: one$"):
        registry.resolve("stray_estimator:make", [str(tmp_path)])
    assert "stray_estimator" not in sys.modules


def test_a_name_is_registered_once_and_plain():
    registry: Registry = Registry("thing.type", "nlmpc_mj.tests_none")
    registry.register("a", len)
    with pytest.raises(ValueError, match="registered already"):
        registry.register("a", len)
    with pytest.raises(ValueError, match="plain word"):
        registry.register("m:a", len)
    assert registry.resolve("a") is len
    assert registry.names() == ["a"] and registry.shipped() == []


def test_an_installed_packages_entry_point_is_a_name(tmp_path, monkeypatch):
    """A package that declares [project.entry-points."nlmpc_mj.controllers"] mine = "..." : its metadata on the
    path is enough for the name to resolve (nothing of it is imported until the factory is called)."""
    dist = tmp_path / "mine_pkg-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mine-pkg\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[nlmpc_mj.tests_eps]\ntwice = mine_mod:twice\nbad = mine_mod:nothing\n")
    (tmp_path / "mine_mod.py").write_text("def twice(x):\n    return 2 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry: Registry = Registry("thing.type", "nlmpc_mj.tests_eps")
    assert registry.names() == ["twice", "bad"]
    assert registry.resolve("twice")(21) == 42
    assert not registry.entry("twice").shipped
    with pytest.raises(PluginError, match=r"entry point bad = 'mine_mod:nothing' does not load: AttributeError"):
        registry.resolve("bad")(1)
    assert registry.target("twice").__name__ == "twice"  # the loaded object, whose signature says what it takes


def test_load_attr_follows_dotted_attributes_and_keeps_the_path_once(tmp_path):
    (tmp_path / "nested_mod.py").write_text("class Outer:\n    class Inner:\n        pass\n")
    assert load_attr("nested_mod:Outer.Inner", [str(tmp_path)]).__qualname__ == "Outer.Inner"
    load_attr("nested_mod:Outer", [str(tmp_path)])
    assert sys.path.count(str(tmp_path)) == 1 and sys.path[0] == str(tmp_path)


@pytest.mark.parametrize(
    ("kind", "valid"),
    [
        ("reference.type", "setpoint, circle, figure_eight, velocity"),
        ("plant.type", "unknown type 'nosuch'; valid: kinematic, mujoco"),
    ],
)
def test_unknown_plant_and_reference_types_list_the_valid_ones(kind, valid):
    with pytest.raises(Exception, match=valid):
        load_config("paper/fig07_exponential", [f"{kind}=nosuch"])
