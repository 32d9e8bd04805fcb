"""Named trees through the ``bt_manip.trees`` entry point: YAML resources, callables, conflicts,
the stock trees."""

from __future__ import annotations

import sys

import pytest

from bt_manip.framework.errors import DuplicatePrimitiveError, TreeFileError
from bt_manip.framework.plugin_selection import PluginSelection
from bt_manip.framework.spec import P, TreeSpec, tree
from bt_manip.framework.spec_yaml import dumps
from bt_manip.framework.tree_catalogue import TreeCatalogue, default_catalogue, load_tree
from bt_manip.testing.fake_distributions import make_distribution

GROUP = "bt_manip_test.trees"

TREES_SOURCE = """
from bt_manip.framework.spec import P, tree

def pinch_demo():
    return tree("pinch_demo", P.Fails(), description="built in Python")

def not_a_tree():
    return 42

def raises():
    raise RuntimeError("no tree today")
"""


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for module in [m for m in sys.modules if m.startswith("acme_trees")]:
        del sys.modules[module]


def make_acme(root, name="acme-trees", entries=None):
    yaml_text = dumps(tree("from_yaml", P.PushFor(duration_s=0.5), description="a YAML tree"))
    make_distribution(
        root,
        name,
        "1.0",
        {
            GROUP: entries
            or {
                "from_yaml": "acme_trees:from_yaml.yaml",
                "pinch_demo": "acme_trees.trees:pinch_demo",
                "not_a_tree": "acme_trees.trees:not_a_tree",
                "raises": "acme_trees.trees:raises",
                "missing_file": "acme_trees:nope.yaml",
            }
        },
        {"acme_trees.__init__": "", "acme_trees.trees": TREES_SOURCE},
    )
    (root / "acme_trees" / "from_yaml.yaml").write_text(yaml_text)


def test_yaml_and_callable_trees_are_found_by_name(plugin_path):
    make_acme(plugin_path)
    catalogue = TreeCatalogue.from_entry_points(GROUP, PluginSelection(autoload=True))
    assert "acme_trees" not in sys.modules  # listing imports nothing
    from_yaml = catalogue.entry("from_yaml")
    assert from_yaml.distribution == "acme-trees 1.0" and from_yaml.is_yaml
    assert from_yaml.source == "acme_trees/from_yaml.yaml"
    spec = from_yaml.load()
    assert spec.description == "a YAML tree" and spec.source == str(from_yaml.path())
    demo = load_tree("pinch_demo", catalogue)
    assert isinstance(demo, TreeSpec) and demo.description == "built in Python"
    assert demo.source == "<tree pinch_demo from acme_trees.trees:pinch_demo>"
    with pytest.raises(TreeFileError, match="returned int 42, not a TreeSpec"):
        catalogue.entry("not_a_tree").load()
    with pytest.raises(TreeFileError, match="'acme-trees 1.0'.*RuntimeError: no tree today"):
        catalogue.entry("raises").load()
    with pytest.raises(TreeFileError, match="has no file 'nope.yaml'"):
        catalogue.entry("missing_file").load()
    with pytest.raises(TreeFileError, match="did you mean 'pinch_demo'"):
        catalogue.entry("pinch_dmeo")


def test_duplicate_tree_name_fails_only_on_lookup_and_prefer_chooses(plugin_path):
    make_acme(plugin_path)
    other = {"from_yaml": "other_trees:from_yaml.yaml"}
    make_distribution(plugin_path, "other-trees", "2.0", {GROUP: other})
    catalogue = TreeCatalogue.from_entry_points(GROUP, PluginSelection(autoload=True))
    assert list(catalogue.conflicts()) == ["from_yaml"]
    with pytest.raises(DuplicatePrimitiveError, match="tree name 'from_yaml'.*other-trees 2.0"):
        catalogue.entry("from_yaml")
    assert catalogue.entry("pinch_demo").load().main == "pinch_demo"  # the rest works
    chosen = TreeCatalogue.from_entry_points(
        GROUP, PluginSelection(autoload=True, prefer={"from_yaml": "acme-trees"})
    )
    assert chosen.entry("from_yaml").load().main == "from_yaml"


def test_autoload_off_says_why_a_plugin_tree_is_unknown(plugin_path):
    make_acme(plugin_path)
    catalogue = TreeCatalogue.from_entry_points(GROUP, PluginSelection(autoload=False))
    with pytest.raises(TreeFileError, match="provided by acme-trees 1.0, but autoload is off"):
        catalogue.entry("pinch_demo")


def test_load_tree_takes_a_spec_a_file_or_a_name(tmp_path):
    spec = tree("mine", P.Grasp())
    assert load_tree(spec) is spec
    path = tmp_path / "mine.yaml"
    path.write_text(dumps(spec))
    assert load_tree(path) == spec


def test_stock_trees_are_entry_points_of_bt_manip():
    entries = {e.name: e for e in default_catalogue().entries()}
    assert {"level1", "level2", "level3", "level4"} <= set(entries)
    for level in (1, 2, 3, 4):
        entry = entries[f"level{level}"]
        assert entry.distribution.startswith("bt-manip ")
        assert entry.source == f"bt_manip.trees/level{level}.yaml"
        assert load_tree(f"level{level}").main == f"level{level}"
