"""Fixtures for framework tests: an isolated registry of fake primitives, a clean blackboard."""

from __future__ import annotations

import sys
from pathlib import Path

import py_trees
import pytest

from bt_manip.framework.registry import Registry, default_registry
from bt_manip.framework.tree_catalogue import default_catalogue
from bt_manip.testing.fake_primitives import FAKES

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "bt_manip_wiggle"
"""The example third-party plugin package."""


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture
def registry() -> Registry:
    reg = Registry()
    for cls in FAKES:
        reg.register(cls, distribution="fakes")
    return reg


# Markers by room: tests under tests/framework/ need neither the simulator nor the robot model
# (``pytest -m framework`` runs them alone); every other folder is marked ``sim``.
_FRAMEWORK_DIR = "framework"


def pytest_collection_modifyitems(config, items):
    for item in items:
        room = item.path.parent.name
        item.add_marker(pytest.mark.framework if room == _FRAMEWORK_DIR else pytest.mark.sim)


@pytest.fixture
def installed_example(tmp_path, monkeypatch):
    """Make the example importable and visible to importlib.metadata, as pip would."""
    info = tmp_path / "bt_manip_wiggle-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: bt-manip-wiggle\nVersion: 0.1.0\n")
    # the entry points exactly as the example's pyproject.toml declares them
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    text = ""
    for group in ("bt_manip.primitives", "bt_manip.trees"):
        entries = project["entry-points"][group]
        text += f"[{group}]\n" + "".join(f"{n} = {t}\n" for n, t in entries.items())
    (info / "entry_points.txt").write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(EXAMPLE))
    default_registry.cache_clear()  # the installed plugins and trees changed
    default_catalogue.cache_clear()
    yield
    default_registry.cache_clear()
    default_catalogue.cache_clear()
    for name in [m for m in sys.modules if m.startswith("bt_manip_wiggle")]:
        del sys.modules[name]
