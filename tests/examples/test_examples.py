"""The numbered example scripts run, on short episodes."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def load(name: str) -> ModuleType:
    """Import ``examples/<name>.py`` as a module (the file names start with a digit)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_01_runs_an_episode(capsys):
    score = load("01_run_an_episode").main(["--level", "1", "--seed", "0", "--duration", "2"])
    assert score < 0.0
    assert "Grasp" in capsys.readouterr().out  # the timeline is printed


def test_02_builds_a_tree_in_python_and_runs_it(capsys):
    score = load("02_tree_in_python").main(["--level", "3", "--seed", "1", "--duration", "4"])
    out = capsys.readouterr().out
    assert "Reposition" in out and "two-finger grasp" in out  # the YAML of the built tree
    assert score < 0.0


def test_03_tests_a_primitive_with_the_fakes():
    assert load("03_primitive_with_fakes").test_tap() == pytest.approx(0.01, abs=1e-6)


def test_04_plugin_primitive_lifts_and_holds(installed_example):
    rows = load("04_plugin_package").main(["--seeds", "1", "--duration", "5"])
    (row,) = rows
    assert row["lift_succeeded"] and row["failures"] == []
    assert row["height_at_lift_end_m"] == pytest.approx(0.08, abs=0.003)
