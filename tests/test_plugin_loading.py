"""The core reaches the plugins only through the registries (duavnet.plugins), loudly."""

from __future__ import annotations

import subprocess
import sys
import types

import pytest

from duavnet import plugins
from duavnet.config import build_config
from duavnet.errors import UnknownNameError
from duavnet.registry import Registry, load_object
from duavnet.simulation import Simulation
from duavnet.tools.imports import cycles, discover, edges, package_dirs, plugin_imports


def test_duavnet_has_no_import_cycle_and_no_core_import_of_a_plugin():
    mods = discover(package_dirs())
    es = edges(mods)
    assert cycles(mods, es) == []
    assert [(e.src, e.dst, e.kind) for e in plugin_imports(es)] == []


def test_importing_the_core_imports_no_plugin_package():
    code = ("import sys, duavnet, duavnet.simulation, duavnet.config, duavnet.node; "
            "print(sorted(m for m in sys.modules if m.startswith("
            "('duavnet.protocols', 'duavnet.channels'))))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"


@pytest.fixture
def holder(monkeypatch, tmp_path):
    """A registry in a module ``w21_holder`` that the plugin files below register into."""
    mod = types.ModuleType("w21_holder")
    mod.REG = Registry("gadget", "gadget.name", plugins=("w21_plug_a",))
    monkeypatch.setitem(sys.modules, "w21_holder", mod)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("w21_plug_a", "w21_plug_broken"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    (tmp_path / "w21_plug_a.py").write_text("import w21_holder\nw21_holder.REG.add('a', 1)\n")
    (tmp_path / "w21_plug_broken.py").write_text(
        "import w21_no_such_dependency\nimport w21_holder\nw21_holder.REG.add('b', 2)\n")
    return mod


def test_registry_imports_its_plugin_modules_at_the_first_lookup(holder):
    reg = holder.REG
    reg.add("own", 0)  # registering does not load
    assert "w21_plug_a" not in sys.modules
    assert reg.get("a") == 1 and "w21_plug_a" in sys.modules
    assert reg.names() == ["a", "own"] and len(reg) == 2 and "a" in reg
    assert reg.remove("own") == 0 and reg.names() == ["a"]
    with pytest.raises(UnknownNameError, match="did you mean 'a'"):
        reg.get("A ")


def test_a_broken_plugin_module_is_an_import_error_not_a_missing_name(holder):
    reg = Registry("gadget", "gadget.name", plugins=("w21_plug_a", "w21_plug_broken"))
    for ask in (lambda: reg.get("a"), reg.names, lambda: "b" in reg):
        with pytest.raises(ModuleNotFoundError, match="w21_no_such_dependency"):
            ask()
    with pytest.raises(ModuleNotFoundError):
        load_object("w21_no_such_module:Thing")
    with pytest.raises(AttributeError):
        load_object("duavnet.plugins:NoSuchThing")
    assert load_object("duavnet.plugins:Channel") is plugins.Channel


def test_a_broken_observer_fails_the_run_instead_of_dropping_its_fields(monkeypatch, holder):
    cfg = build_config({"swarm": {"n_duavs": 4}, "sim": {"max_time": 5}})
    names = [c.__name__ for c in plugins.observer_classes()]
    assert names == ["PhysicsObserver", "ClusterObserver", "MissionObserver", "InvariantMonitor"]
    monkeypatch.setattr(plugins, "OBSERVERS", (*plugins.OBSERVERS, "w21_plug_broken:Obs"))
    with pytest.raises(ModuleNotFoundError, match="w21_no_such_dependency"):
        Simulation(cfg)


@pytest.mark.parametrize("reg", [plugins.PROTOCOLS, plugins.MISSIONS, plugins.RANGE_MODELS,
                                 plugins.LATENCY_MODELS, plugins.LOSS_MODELS],
                         ids=lambda r: r.key)
def test_every_built_in_plugin_comes_from_a_module_its_registry_names(reg):
    assert reg.names()
    for name in reg.names():
        assert reg.get(name).__module__ in reg.plugins, name


def test_plugin_packages_re_export_the_core_registries():
    import duavnet.channels as channels
    import duavnet.protocols as protocols

    assert protocols.PROTOCOLS is plugins.PROTOCOLS and protocols.MISSIONS is plugins.MISSIONS
    assert channels.LOSS_MODELS is plugins.LOSS_MODELS
    assert channels.make_channel is plugins.make_channel
    assert channels.Channel is plugins.Channel
