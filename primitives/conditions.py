"""Stock conditions: ``ObjectGrasped`` and ``YawAligned``.

Conditions read the blackboard (and the context's fingertip positions); they never command the
fingers, so a guard that re-checks them every tick is cheap and safe.
"""

from __future__ import annotations

import math

import numpy as np

from bt_manip.manifest import Manifest, Param
from bt_manip.primitive import Condition


def _wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class ObjectGrasped(Condition):
    """True while a grasp exists and every fingertip is near the estimated object centre."""

    manifest = Manifest(
        name="ObjectGrasped",
        summary="A grasp is recorded and all three fingertips are near the estimated object.",
        params=(
            Param(
                "max_tip_distance_m",
                float,
                "largest tip-to-object-centre distance",
                default=0.05,
                units="m",
                bounds=(0.005, 0.2),
            ),
        ),
        reads=("grasp", "object_pose"),
        failure_reasons=("no_grasp", "object_dropped", "object_not_seen"),
    )

    def check(self) -> bool:
        if self.read("grasp") is None:
            self.fail("no_grasp", "no grasp on the blackboard")
            return False
        pose = self.read("object_pose")
        if pose is None:
            self.fail("object_not_seen", "no object pose estimate yet")
            return False
        tips = self._require_context().tip_positions()
        distances = np.linalg.norm(tips - np.asarray(pose.position, dtype=float), axis=1)
        limit = self.params.max_tip_distance_m
        if float(distances.max()) > limit:
            self.fail(
                "object_dropped",
                f"tip distances {np.round(distances, 4).tolist()} m exceed {limit} m",
            )
            return False
        return True


class YawAligned(Condition):
    """True when the object's long-axis yaw (table plane) is within tolerance of the goal's."""

    manifest = Manifest(
        name="YawAligned",
        summary="The object's long-axis yaw is within tolerance of the goal's (table plane).",
        params=(
            Param(
                "tolerance_rad",
                float,
                "largest accepted yaw error",
                default=math.pi / 4,
                units="rad",
                bounds=(0.0, math.pi),
            ),
            Param(
                "min_horizontal",
                float,
                "goal long axes steeper than this horizontal "
                "component count as aligned (turning on the table cannot help)",
                default=0.3,
                bounds=(0.0, 1.0),
            ),
        ),
        reads=("object_pose", "goal_pose"),
        failure_reasons=("yaw_not_aligned", "object_not_seen"),
    )

    def check(self) -> bool:
        from bt_manip.cuboid import long_axis

        pose = self.read("object_pose")
        if pose is None:
            self.fail("object_not_seen", "no object pose estimate yet")
            return False
        goal = self.read("goal_pose")
        goal_axis = long_axis(np.asarray(goal.orientation, dtype=float))
        if float(np.hypot(goal_axis[0], goal_axis[1])) < self.params.min_horizontal:
            return True
        axis = long_axis(np.asarray(pose.orientation, dtype=float))
        error = _wrap_angle(math.atan2(goal_axis[1], goal_axis[0]) - math.atan2(axis[1], axis[0]))
        if abs(error) > self.params.tolerance_rad:
            self.fail("yaw_not_aligned", f"yaw error {math.degrees(error):.1f} deg")
            return False
        return True
