"""A primitive that commands a squeeze, then raises in ``on_running`` on its third tick."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from bt_manip.control.command import FingertipSetpoint
from bt_manip.framework.manifest import Manifest
from bt_manip.framework.primitive import Primitive


class _Press:
    def __init__(self, tips: np.ndarray) -> None:
        self.tips = tips

    def setpoint(self, t: float) -> FingertipSetpoint:
        return FingertipSetpoint(position=self.tips, force=np.full((3, 3), 0.2))


class RaisesInUpdate(Primitive):
    """Press with 0.2 N per axis, then raise ZeroDivisionError on the third tick."""

    manifest = Manifest(name="RaisesInUpdate", summary="Raise in on_running (test plugin).")

    def on_start(self) -> None:
        self.ticks = 0
        self.command(_Press(self.context.tip_positions()))

    def on_running(self) -> Status:
        self.ticks += 1
        if self.ticks >= 3:
            return Status.SUCCESS if 1 / 0 else Status.FAILURE
        return Status.RUNNING
