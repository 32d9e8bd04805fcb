"""The RRC 2020 Phase 3 task: the cuboid, the levels, goal sampling, the official cost and goal
files.
"""

from typing import Any


def __getattr__(name: str) -> Any:
    """Old flat names (``bt_manip.task.sample_goal`` of bt_manip 0.1) forward to
    :mod:`bt_manip.task.goals` with a DeprecationWarning, for one release."""
    import importlib
    import importlib.util

    from bt_manip._moved import warn_moved

    if importlib.util.find_spec(f"bt_manip.task.{name}") is not None:
        return importlib.import_module(f"bt_manip.task.{name}")  # a submodule, not an old name
    goals = importlib.import_module("bt_manip.task.goals")
    if name.startswith("_") or not hasattr(goals, name):
        raise AttributeError(f"module 'bt_manip.task' has no attribute {name!r}")
    warn_moved(f"bt_manip.task.{name}", f"bt_manip.task.goals.{name}")
    return getattr(goals, name)
