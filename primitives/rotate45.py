"""``Rotate45``: turn the grasped cuboid on the table about the vertical axis (placeholder).

Registered under the stock entry point ``Rotate45``; FAILS with reason ``not_implemented`` until
the primitives issue lands.
"""

from __future__ import annotations

import math

from py_trees.common import Status

from bt_manip.manifest import Manifest, Param
from bt_manip.primitive import Primitive


class Rotate45(Primitive):
    """Rotate the grasped cuboid by at most 45 degrees towards the goal yaw."""

    manifest = Manifest(
        name="Rotate45",
        summary="Turn the grasped cuboid on the table by up to 45 deg towards the goal yaw.",
        params=(
            Param(
                "max_angle_rad",
                float,
                "largest turn per call",
                default=math.pi / 4,
                units="rad",
                bounds=(0.0, math.pi / 4),
            ),
            Param(
                "angular_speed_rad_s",
                float,
                "turn speed",
                default=0.5,
                units="rad/s",
                bounds=(0.05, 2.0),
            ),
        ),
        reads=("object_pose", "goal_pose", "grasp"),
        failure_reasons=("not_implemented", "no_grasp", "object_dropped"),
    )

    def on_running(self) -> Status:
        return self.fail("not_implemented", "Rotate45 is a placeholder until the primitives land")
