"""Installed test support: fakes for tests without the simulator and the control-stack harness."""

from typing import Any


def __getattr__(name: str) -> Any:
    """Old flat names (``bt_manip.testing.make_fake_context`` of bt_manip 0.1) forward to
    :mod:`bt_manip.testing.fakes` with a DeprecationWarning, for one release."""
    import importlib
    import importlib.util

    from bt_manip._moved import warn_moved

    if importlib.util.find_spec(f"bt_manip.testing.{name}") is not None:
        return importlib.import_module(f"bt_manip.testing.{name}")  # a submodule, not an old name
    fakes = importlib.import_module("bt_manip.testing.fakes")
    if name.startswith("_") or not hasattr(fakes, name):
        raise AttributeError(f"module 'bt_manip.testing' has no attribute {name!r}")
    warn_moved(f"bt_manip.testing.{name}", f"bt_manip.testing.fakes.{name}")
    return getattr(fakes, name)
