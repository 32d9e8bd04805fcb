"""The example third-party package adds a primitive and a named tree through entry points; the
tree is found by name and runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bt_manip.framework.build import build
from bt_manip.framework.registry import Registry
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.tree_catalogue import TreeCatalogue
from bt_manip.framework.validation import validate_file
from bt_manip.testing.fakes import FakePose, make_fake_context

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "bt_manip_wiggle"


def test_example_plugin_is_discovered_and_its_tree_runs(installed_example):
    registry = Registry.from_entry_points(autoload=True)
    entry = registry.entry("Wiggle")
    assert entry.distribution == "bt-manip-wiggle 0.1.0" and not entry.loaded
    assert "Grasp" in registry  # the stock primitives are still there
    tree_entry = TreeCatalogue.from_entry_points().entry("wiggle")
    assert tree_entry.distribution == "bt-manip-wiggle 0.1.0"
    assert tree_entry.source == "bt_manip_wiggle/wiggle.yaml"
    assert tree_entry.path() == EXAMPLE / "bt_manip_wiggle" / "wiggle.yaml"
    spec, issues = validate_file(tree_entry.path(), registry)
    assert issues == []
    context = make_fake_context()
    start_tips = context.tip_positions()
    built = build(spec, registry, context)
    runner = Runner(
        built,
        goal_pose=FakePose(),
        level=1,
        config=RunnerConfig(duration_s=1.5),
    )
    result = runner.run()
    assert result.error is None and result.tree_status == "SUCCESS"
    wiggles = [e for e in result.timeline if e.path == "wiggle/Repeat/Wiggle"]
    # py_trees' Repeat restarts its child on the tick after a success (4 ms at 250 Hz)
    assert [(w.start_s, w.end_s, w.status) for w in wiggles] == [
        (0.0, 0.5, "SUCCESS"),
        (0.504, 1.004, "SUCCESS"),
    ]
    # the controller was asked to follow the circle: 5 mm radius around the start tips
    setpoints = context.controller.setpoints
    offsets = np.array([np.linalg.norm(s.position[0] - start_tips[0]) for s in setpoints[:500]])
    assert offsets.max() == pytest.approx(0.01, abs=1e-4)  # the circle's far side: 2 r
