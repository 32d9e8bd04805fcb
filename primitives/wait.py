"""``Wait``: let ``duration_s`` of simulation time pass without commanding anything.

The fingertips keep tracking whatever command is current (a hold, a parked pose, the end of a
release), so a tree that has spent every strategy's attempt budget "holds what it has" for a
moment before it re-reads the state and starts a fresh cycle, instead of re-planning every tick.
"""

from __future__ import annotations

from py_trees.common import Status

from bt_manip import Manifest, Param, Primitive


class Wait(Primitive):
    """Succeed after ``duration_s`` of simulation time; the current command stays as it is."""

    manifest = Manifest(
        name="Wait",
        summary="Let time pass, holding whatever the fingers do now (no new command).",
        params=(
            Param(
                "duration_s",
                float,
                "how long to wait",
                default=0.5,
                units="s",
                bounds=(0.0, 120.0),
            ),
        ),
        resources=(),
    )

    def on_start(self) -> None:
        self._until = self.now() + self.params.duration_s

    def on_running(self) -> Status:
        if self.now() + 1e-9 >= self._until:
            return Status.SUCCESS
        return Status.RUNNING
