"""Registry: entry-point discovery, laziness, duplicates, broken plugins, autoload switch."""

from __future__ import annotations

import sys
import textwrap

import pytest

from bt_manip.framework.errors import (
    DuplicatePrimitiveError,
    PluginLoadError,
    UnknownPrimitiveError,
)
from bt_manip.framework.registry import AUTOLOAD_ENV, Registry
from bt_manip.testing.fake_primitives import Fails, PushFor

GROUP = "bt_manip_test.primitives"


def make_distribution(root, name, version, entries, modules=None):
    """A fake installed distribution: a ``*.dist-info`` with entry_points.txt under ``root``."""
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entries.items())
    (info / "entry_points.txt").write_text(f"[{GROUP}]\n{lines}")
    for module, source in (modules or {}).items():
        (root / f"{module}.py").write_text(textwrap.dedent(source))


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


def test_duplicate_name_across_distributions_is_an_error_naming_both(plugin_path):
    make_distribution(plugin_path, "acme-prims", "1.2", {"Nudge": "acme_nudge:Nudge"})
    make_distribution(plugin_path, "other-prims", "0.3", {"Nudge": "other:Nudge"})
    with pytest.raises(DuplicatePrimitiveError) as info:
        Registry.from_entry_points(GROUP, autoload=True)
    message = str(info.value)
    assert "acme-prims 1.2" in message and "other-prims 0.3" in message and "'Nudge'" in message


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


def test_autoload_switch_keeps_only_allowed_distributions(plugin_path, monkeypatch):
    make_distribution(plugin_path, "acme-prims", "1.2", {"Nudge": "acme_nudge:Nudge"})
    monkeypatch.setenv(AUTOLOAD_ENV, "1")
    assert Registry.from_entry_points(GROUP).names() == []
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
