"""Installed test support: fakes for tests without the simulator and the control-stack harness."""

from bt_manip._moved import old_name_forwarder

__getattr__ = old_name_forwarder(__name__, "bt_manip.testing.fakes")
"""Old flat names of bt_manip 0.1 forward to :mod:`bt_manip.testing.fakes`
(DeprecationWarning), for one release."""
