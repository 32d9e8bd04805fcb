"""Registry: entry-point discovery, laziness, duplicates and how to choose, broken plugins,
autoload switch."""

from __future__ import annotations

import sys

import pytest

from bt_manip.framework.errors import (
    DuplicatePrimitiveError,
    PluginLoadError,
    UnknownPrimitiveError,
)
from bt_manip.framework.plugin_selection import PluginSelection
from bt_manip.framework.registry import AUTOLOAD_ENV, Registry
from bt_manip.testing.fake_distributions import make_distribution as fake_distribution
from bt_manip.testing.fake_primitives import Fails, PushFor

GROUP = "bt_manip_test.primitives"


def make_distribution(root, name, version, entries, modules=None):
    """A fake installed distribution declaring ``entries`` in the test group."""
    return fake_distribution(root, name, version, {GROUP: entries}, modules)


PLUGIN_SOURCE = """
from py_trees.common import Status
from bt_manip.framework.manifest import Manifest
from bt_manip.framework.primitive import Primitive

IMPORTED = True

class Nudge(Primitive):
    manifest = Manifest(name="Nudge", summary="A plugin primitive.")
    def on_running(self):
        return Status.SUCCESS
"""


SOLO_SOURCE = """
class Solo(Primitive):
    manifest = Manifest(name="Solo", summary="Another plugin primitive.")
"""


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for module in ("acme_nudge", "acme_broken", "acme_notaclass"):
        sys.modules.pop(module, None)


def test_discovery_is_lazy_and_names_the_distribution(plugin_path):
    make_distribution(
        plugin_path,
        "acme-prims",
        "1.2",
        {"Nudge": "acme_nudge:Nudge"},
        {"acme_nudge": PLUGIN_SOURCE},
    )
    registry = Registry.from_entry_points(GROUP, autoload=True)
    assert registry.names() == ["Nudge"]
    entry = registry.entry("Nudge")
    assert entry.distribution == "acme-prims 1.2"
    assert entry.target == "acme_nudge:Nudge"
    assert not entry.loaded and "acme_nudge" not in sys.modules  # listing imports nothing
    cls = registry.get("Nudge")
    assert cls.manifest.summary == "A plugin primitive."
    assert sys.modules["acme_nudge"].IMPORTED


def test_duplicate_name_fails_only_where_it_is_looked_up_naming_both(plugin_path):
    make_distribution(
        plugin_path,
        "acme-prims",
        "1.2",
        {"Nudge": "acme_nudge:Nudge", "Solo": "acme_nudge:Solo"},
        {"acme_nudge": PLUGIN_SOURCE + SOLO_SOURCE},
    )
    make_distribution(plugin_path, "other-prims", "0.3", {"Nudge": "other:Nudge"})
    registry = Registry.from_entry_points(GROUP, autoload=True)  # discovery does not raise
    assert registry.names() == ["Nudge", "Solo"] and "Nudge" in registry
    assert [e.distribution for e in registry.conflicts()["Nudge"]] == [
        "acme-prims 1.2",
        "other-prims 0.3",
    ]
    with pytest.raises(DuplicatePrimitiveError) as info:
        registry.get("Nudge")
    message = str(info.value)
    assert "acme-prims 1.2" in message and "other-prims 0.3" in message and "'Nudge'" in message
    assert "--prefer Nudge=acme-prims" in message
    assert registry.get("Solo").manifest.name == "Solo"  # every other name still works
    assert registry.load_all() == []  # a conflict is not a load error; it raises when used


def test_prefer_and_deny_choose_between_duplicates(plugin_path):
    make_distribution(
        plugin_path,
        "acme-prims",
        "1.2",
        {"Nudge": "acme_nudge:Nudge"},
        {"acme_nudge": PLUGIN_SOURCE},
    )
    make_distribution(plugin_path, "other-prims", "0.3", {"Nudge": "other:Nudge"})
    preferred = Registry.from_entry_points(
        GROUP, selection=PluginSelection(autoload=True, prefer={"Nudge": "Acme_Prims"})
    )
    assert preferred.conflicts() == {}
    assert preferred.get("Nudge").manifest.summary == "A plugin primitive."
    denied = Registry.from_entry_points(
        GROUP, selection=PluginSelection(autoload=True, deny=("acme-prims",))
    )
    assert denied.entry("Nudge").distribution == "other-prims 0.3"
    nobody = Registry.from_entry_points(
        GROUP, selection=PluginSelection(autoload=True, prefer={"Nudge": "third-prims"})
    )
    with pytest.raises(UnknownPrimitiveError, match="--prefer Nudge=third-prims names no"):
        nobody.get("Nudge")
    with pytest.raises(UnknownPrimitiveError, match="other-prims 0.3, but it is denied"):
        Registry.from_entry_points(
            GROUP, selection=PluginSelection(autoload=True, deny=("acme-prims", "other-prims"))
        ).get("Nudge")


def test_broken_plugin_is_reported_with_distribution_and_error(plugin_path):
    make_distribution(
        plugin_path,
        "acme-broken",
        "0.1",
        {"Broken": "acme_broken:Broken", "NotAClass": "acme_notaclass:thing"},
        {"acme_broken": "import does_not_exist_xyz\n", "acme_notaclass": "thing = 42\n"},
    )
    registry = Registry.from_entry_points(GROUP, autoload=True)
    errors = registry.load_all()
    assert len(errors) == 2  # not skipped: both are reported
    by_name = {e.name: e for e in errors}
    assert by_name["Broken"].distribution == "acme-broken 0.1"
    assert "ModuleNotFoundError" in by_name["Broken"].reason
    assert "does_not_exist_xyz" in str(by_name["Broken"])
    assert "not a bt_manip Primitive" in by_name["NotAClass"].reason
    with pytest.raises(PluginLoadError, match="acme-broken 0.1"):
        registry.get("Broken")
    # the import error's own traceback is kept, for --debug
    assert "import does_not_exist_xyz" in by_name["Broken"].traceback_text
    assert by_name["NotAClass"].traceback_text == ""


def test_autoload_switch_keeps_only_allowed_distributions(plugin_path, monkeypatch):
    make_distribution(plugin_path, "acme-prims", "1.2", {"Nudge": "acme_nudge:Nudge"})
    monkeypatch.setenv(AUTOLOAD_ENV, "1")
    assert Registry.from_entry_points(GROUP).names() == []
    with pytest.raises(UnknownPrimitiveError) as info:
        Registry.from_entry_points(GROUP).get("Nudge")
    assert f"provided by acme-prims 1.2, but {AUTOLOAD_ENV} is set" in str(info.value)
    assert "--plugin-allow acme-prims" in str(info.value)
    assert Registry.from_entry_points(GROUP, allow=["acme_prims"]).names() == ["Nudge"]
    monkeypatch.setenv(AUTOLOAD_ENV, "0")
    assert Registry.from_entry_points(GROUP).names() == ["Nudge"]


def test_explicit_register_duplicates_and_did_you_mean():
    registry = Registry()
    registry.register(PushFor)
    registry.register(PushFor)  # same class again: harmless (re-imported module)
    with pytest.raises(DuplicatePrimitiveError, match="<registered>"):
        registry.register(_renamed(Fails, "PushFor"), distribution="notebook")
    registry.register(_renamed(Fails, "PushFor"), replace=True)
    with pytest.raises(UnknownPrimitiveError, match="did you mean 'PushFor'"):
        registry.get("PushFro")
    with pytest.raises(TypeError, match="not a Primitive"):
        registry.register(int)


def test_register_works_as_decorator():
    registry = Registry()

    @registry.register
    class Local(Fails):
        manifest = Fails.manifest.__class__(name="Local", summary="local", failure_reasons=())

    assert registry.get("Local") is Local


def test_stock_primitives_are_entry_points():
    registry = Registry.from_entry_points(autoload=False)  # the stock distribution stays
    assert {"Grasp", "Rotate45", "Reposition", "ObjectGrasped", "YawAligned"} <= set(
        registry.names()
    )
    assert registry.entry("Grasp").distribution.startswith("bt-manip ")
    assert registry.load_all() == []


def _renamed(cls, name):
    from bt_manip.framework.manifest import Manifest

    return type(
        name,
        (cls,),
        {"manifest": Manifest(name=name, summary="renamed", failure_reasons=("blocked",))},
    )
