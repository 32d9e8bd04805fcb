"""``Rotate45``: turn the grasped cuboid about the vertical by up to 45 deg, then let go.

The turn goes towards the goal direction of the long axis, sign included (level 4 scores it):
the signed yaw error between the long axis and the goal long axis' projection on the table,
clipped to ``max_angle_rad`` and to ``planned_turn_rad`` when Grasp(purpose="rotate") found only
a smaller turn within reach. The cuboid is lifted by ``hover_m`` so it does not scrape the
table, turned about its centre along a Ruckig trajectory, set down again, and released: the tips
back away from the faces by ``release_distance_m`` and rise to ``retreat_height_m``, so the tree
can grasp again for the next turn.
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status

from bt_manip import FingertipTrajectory, Manifest, MotionLimits, ObjectPath, Param, Primitive
from bt_manip.manipulation import GraspState, drop_message, turned_pose, yaw_error
from bt_manip.primitives.params import DROP_DISTANCE_PARAM, RELEASE_PARAMS


class Rotate45(Primitive):
    """Rotate the grasped cuboid on the table by at most 45 degrees towards the goal yaw."""

    manifest = Manifest(
        name="Rotate45",
        summary="Turn the grasped cuboid on the table by up to 45 deg towards the goal yaw, "
        "then release.",
        params=(
            Param(
                "max_angle_rad",
                float,
                "largest turn per run",
                default=0.785398,
                units="rad",
                bounds=(0.0, 0.785398),
            ),
            Param(
                "angular_speed_rad_s",
                float,
                "turn speed",
                default=1.5,
                units="rad/s",
                bounds=(0.05, 4.0),
            ),
            Param(
                "hover_m",
                float,
                "lift off the table while turning",
                default=0.004,
                units="m",
                bounds=(0.0, 0.03),
            ),
            *RELEASE_PARAMS,
            DROP_DISTANCE_PARAM,
        ),
        reads=("object_pose", "goal_pose", "grasp", "planned_turn_rad"),
        writes=("grasp",),
        failure_reasons=("no_grasp", "object_dropped"),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._state: GraspState | None = self.read("grasp")
        self._path: ObjectPath | None = None
        self._release: FingertipTrajectory | None = None

    def on_running(self) -> Status:
        if self._state is None:
            return self.fail("no_grasp", "no grasp on the blackboard: run Grasp first")
        now = self.now()
        if self._path is None:
            self._start_turn(now)
            return Status.RUNNING
        if self._release is None:
            dropped = self._dropped()
            if dropped:
                self.write("grasp", None)
                return self.fail("object_dropped", dropped)
            if self._path.finished(now):
                self._start_release(now)
            return Status.RUNNING
        if self._release.finished(now):
            return Status.SUCCESS
        return Status.RUNNING

    def _start_turn(self, now: float) -> None:
        assert self._state is not None
        held = self._state.command
        start = held.reference(now)
        start_pose = (np.asarray(start.position), np.asarray(start.orientation))
        goal = self.read("goal_pose")
        # Grasp(purpose="rotate") may have found only a smaller turn reachable.
        limit = min(self.params.max_angle_rad, self.read("planned_turn_rad", math.inf))
        turn = float(np.clip(yaw_error(start_pose[1], np.asarray(goal.orientation)), -limit, limit))
        up = np.array([0.0, 0.0, self.params.hover_m])
        lifted = (start_pose[0] + up, start_pose[1])
        turned = turned_pose(lifted, turn)
        down = (start_pose[0], turned[1])
        angular = self.params.angular_speed_rad_s
        self._path = held.follow_waypoints(
            now,
            [lifted, turned, down],
            MotionLimits(0.1, 1.0, 20.0),
            MotionLimits(angular, 6.0 * angular, 60.0 * angular),
        )
        self.command(held)
        self.feedback_message = f"turning {np.degrees(turn):.0f} deg"

    def _dropped(self) -> str:
        assert self._state is not None
        estimator = self._require_context().estimator
        return drop_message(estimator, self._state, self.params.drop_distance_m)

    def _start_release(self, now: float) -> None:
        assert self._state is not None
        self._release = self._state.release_trajectory(
            self._require_context().tip_positions(),
            now,
            self.params.release_distance_m,
            self.params.retreat_height_m,
        )
        self.command(self._release)
        self.write("grasp", None)
        self.feedback_message = "released"
