"""``Wiggle``: move every fingertip around a small horizontal circle, then succeed.

A complete third-party primitive in one file: a manifest, a fingertip command that is a
trajectory on simulation time, and the ``on_start`` / ``on_running`` hooks. Failing, raising or
being halted needs no code here: the ``Primitive`` base then replaces this command by a hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Status

from bt_manip.control.command import FingertipSetpoint
from bt_manip.framework.manifest import Manifest, Param
from bt_manip.framework.primitive import Primitive


@dataclass(frozen=True)
class CircleCommand:
    """Tips circle their start positions in the horizontal plane (world frame).

    Attributes:
        centres: (3, 3) circle centres = tip positions at the start, world frame [m].
        radius_m: circle radius [m].
        period_s: time for one turn [s].
        start_s: simulation time at which the motion starts [s].
    """

    centres: NDArray[np.float64]
    radius_m: float
    period_s: float
    start_s: float

    def setpoint(self, t: float) -> FingertipSetpoint:
        """Position and velocity on the circle at simulation time ``t`` [s]."""
        omega = 2.0 * math.pi / self.period_s
        phase = omega * (t - self.start_s)
        # Offset (r cos - r, r sin): starts exactly at the centre point, so no jump at t = start.
        offset = np.array([math.cos(phase) - 1.0, math.sin(phase), 0.0]) * self.radius_m
        velocity = np.array([-math.sin(phase), math.cos(phase), 0.0]) * self.radius_m * omega
        return FingertipSetpoint(position=self.centres + offset, velocity=np.tile(velocity, (3, 1)))


class Wiggle(Primitive):
    """Circle all three fingertips ``cycles`` times, then succeed (holding the last point)."""

    manifest = Manifest(
        name="Wiggle",
        summary="Move every fingertip around a small horizontal circle, then succeed.",
        params=(
            Param("radius_m", float, "circle radius", default=0.01, units="m", bounds=(0.0, 0.03)),
            Param("period_s", float, "time per turn", default=1.0, units="s", bounds=(0.2, 10.0)),
            Param("cycles", int, "number of turns", default=1, bounds=(1, 20)),
        ),
        failure_reasons=(),
        version="0.1.0",
    )

    def on_start(self) -> None:
        """Start the circle at the current tip positions."""
        self.end_s = self.now() + self.params.cycles * self.params.period_s
        self.circle = CircleCommand(
            self.context.tip_positions(), self.params.radius_m, self.params.period_s, self.now()
        )
        self.command(self.circle)

    def on_running(self) -> Status:
        """RUNNING until the last turn is complete."""
        if self.now() < self.end_s:
            return Status.RUNNING
        return Status.SUCCESS
