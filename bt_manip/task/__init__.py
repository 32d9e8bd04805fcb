"""The RRC 2020 Phase 3 task: the cuboid, the levels, goal sampling, the official cost and goal
files.
"""

from bt_manip._moved import old_name_forwarder

__getattr__ = old_name_forwarder(__name__, "bt_manip.task.goals")
"""Old flat names of bt_manip 0.1 forward to :mod:`bt_manip.task.goals`
(DeprecationWarning), for one release."""
