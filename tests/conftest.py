"""Fixtures for framework tests: an isolated registry of fake primitives, a clean blackboard."""

from __future__ import annotations

import py_trees
import pytest

from bt_manip.framework.registry import Registry
from bt_manip.testing.fake_primitives import FAKES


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
