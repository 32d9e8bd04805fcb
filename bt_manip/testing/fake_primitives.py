"""Small fake primitives for framework tests: no simulator, no robot model.

They command the fingertips through the same API as any primitive (``self.command(...)``), so a
tree built from them runs on :func:`bt_manip.testing.fakes.make_fake_context`.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from bt_manip.control.command import FingertipSetpoint, HoldPosition
from bt_manip.framework.manifest import Manifest, Param
from bt_manip.framework.primitive import Condition, Primitive


class PushFor(Primitive):
    """Press with a force at fixed tips for ``duration_s`` of simulation time, then succeed."""

    manifest = Manifest(
        name="PushFor",
        summary="Press with a constant force for a while.",
        params=(
            Param("duration_s", float, "how long", default=0.02, units="s", bounds=(0.0, 10.0)),
            Param("force_n", float, "force on x", default=0.3, units="N", bounds=(0.0, 1.0)),
        ),
        writes=("grasp",),
        failure_reasons=("blocked",),
    )

    def on_start(self) -> None:
        self.t_end = self.now() + self.params.duration_s
        force = np.zeros((3, 3))
        force[:, 0] = self.params.force_n
        tips = self.context.tip_positions()
        self.command(_Pressing(tips, force))
        self.write("grasp", {"tips": tips})

    def on_running(self) -> Status:
        return Status.SUCCESS if self.now() >= self.t_end else Status.RUNNING


class _Pressing:
    def __init__(self, tips, force):
        self.tips, self.force = tips, force

    def setpoint(self, t: float) -> FingertipSetpoint:
        return FingertipSetpoint(position=self.tips, force=self.force)


class Forever(Primitive):
    """Press forever (only a decorator or a halt stops it)."""

    manifest = Manifest(name="Forever", summary="Press until halted.")
    halted = 0

    def on_start(self) -> None:
        force = np.full((3, 3), 0.2)
        self.command(_Pressing(self.context.tip_positions(), force))

    def on_running(self) -> Status:
        return Status.RUNNING

    def on_halted(self) -> None:
        type(self).halted += 1


class Explode(Primitive):
    """Raise after ``after_ticks`` ticks."""

    manifest = Manifest(
        name="Explode",
        summary="Raise an exception in on_running.",
        params=(Param("after_ticks", int, "ticks before raising", default=2, bounds=(0, None)),),
    )

    def on_start(self) -> None:
        self.ticks = 0
        self.command(_Pressing(self.context.tip_positions(), np.full((3, 3), 0.25)))

    def on_running(self) -> Status:
        self.ticks += 1
        if self.ticks > self.params.after_ticks:
            raise RuntimeError("boom")
        return Status.RUNNING


class Fails(Primitive):
    """Fail at once with reason ``blocked``."""

    manifest = Manifest(name="Fails", summary="Fail at once.", failure_reasons=("blocked",))

    def on_running(self) -> Status:
        return self.fail("blocked", "always")


class Flag(Condition):
    """True when the blackboard key ``flag`` is truthy."""

    manifest = Manifest(
        name="Flag",
        summary="Check the flag key.",
        reads=("flag",),
        failure_reasons=("flag_down",),
    )

    def check(self) -> bool:
        return bool(self.read("flag", False))


class HoldStill(Primitive):
    """Hold the current tips; reads goal_pose through a parameter reference."""

    manifest = Manifest(
        name="HoldStill",
        summary="Hold the tips where they are.",
        params=(Param("target", str, "target", default="{goal_pose}"),),
        writes=("flag",),
    )

    def on_start(self) -> None:
        self.command(HoldPosition(self.context.tip_positions()))
        self.write("flag", True)

    def on_running(self) -> Status:
        return Status.RUNNING


class Watch(Primitive):
    """Stays RUNNING, commands nothing (no resources), counts its halts."""

    manifest = Manifest(name="Watch", summary="Watch and count halts.", resources=())
    halted = 0

    def on_running(self) -> Status:
        return Status.RUNNING

    def on_halted(self) -> None:
        type(self).halted += 1


FAKES = (PushFor, Forever, Explode, Fails, Flag, HoldStill, Watch)
"""Every fake, for ``Registry.register`` in a fixture."""
