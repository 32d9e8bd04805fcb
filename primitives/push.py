"""``Push``: slide the cuboid on the table with one fingertip, towards the centre or the goal.

For a cuboid so close to the arena edge that no two fingers reach it (fingertip reach at table
height is small on the far side of each finger), one finger can still get behind it: the tip
comes down beside the side face that looks away from where the cuboid should go, touches it at
its centre (the push goes through the centre of mass, so the cuboid slides rather than spins)
and pushes along that face's inward normal, then backs off and rises. The other fingers hold
still. The face is the one whose inward normal points most nearly along the push; the finger is
the one with the least joint travel that reaches the start, the contact and the end of the push
by IK within the joint limits.

``towards="centre"`` (the default) pushes by ``distance_m`` towards the arena centre, to bring
the cuboid within reach of a grasp. ``towards="goal"`` pushes towards the goal's xy, by the
goal offset's component along the pushed face's normal (at most ``distance_m``): a goal on the
table that no grasp can carry the cuboid to (far out, where a pinch cannot get round the
cuboid) is reached by pushes, each along the face that best points at it; the next push corrects
what is left sideways. With the cuboid within ``stop_within_m`` of the goal (xy) it succeeds
without moving.

Towards the centre, a cuboid that moved less than :data:`MIN_PROGRESS_FRACTION` of
``distance_m`` inwards fails the push with ``object_not_moved`` (judged on the estimate after
the tip has backed off and risen, the cuboid at rest). Towards the goal every push succeeds and
the tree judges the result (``ObjectAtGoal``): the last pushes are small and may leave the cuboid
where it was, within the tolerance already.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from bt_manip import FingertipTrajectory, Manifest, MotionLimits, Param, Primitive
from bt_manip.control.robot import EFFECTIVE_TIP_RADIUS_M
from bt_manip.manipulation import inward_progress, pick_finger, resting_pose
from bt_manip.primitives.params import APPROACH_HEIGHT_PARAM
from bt_manip.task import cuboid

CONTACT_HEIGHT_M = 0.003
"""Push contact height above the cuboid's centre [m] (tip centre at z = 13 mm)."""
STANDOFF_M = 0.02
"""The tip comes down this far out of the face [m]."""
MIN_PROGRESS_FRACTION = 0.25
"""A push towards the centre that moved the cuboid inwards by less than this fraction of
``distance_m`` fails with ``object_not_moved`` (it slid along the wall, or tipped instead of
sliding), so the tree goes on to another way instead of pushing again."""


class Push(Primitive):
    """Slide the cuboid on the table towards the centre with one fingertip."""

    manifest = Manifest(
        name="Push",
        summary="Slide the cuboid on the table towards the arena centre or the goal with one "
        "fingertip.",
        params=(
            Param(
                "towards",
                str,
                "'centre' (the arena centre, by distance_m) or 'goal' (the goal's xy, by at "
                "most distance_m)",
                default="centre",
                choices=("centre", "goal"),
            ),
            Param(
                "distance_m",
                float,
                "how far to push (towards the goal: at most this far)",
                default=0.06,
                units="m",
                bounds=(0.005, 0.15),
            ),
            Param(
                "stop_within_m",
                float,
                "towards the goal: succeed without pushing when the cuboid is this close (xy)",
                default=0.002,
                units="m",
                bounds=(0.0005, 0.05),
            ),
            Param(
                "speed_mps",
                float,
                "largest tip speed per axis",
                default=0.15,
                units="m/s",
                bounds=(0.01, 0.5),
            ),
            APPROACH_HEIGHT_PARAM,
        ),
        reads=("object_pose",),
        reads_optional=("goal_pose",),
        failure_reasons=("no_reachable_push", "object_not_seen", "no_goal", "object_not_moved"),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._trajectory: FingertipTrajectory | None = None
        self._start_xy: np.ndarray | None = None
        self._planned_m = 0.0

    def on_running(self) -> Status:
        now = self.now()
        if self._trajectory is not None:
            return self._finished() if self._trajectory.finished(now) else Status.RUNNING
        estimate = self.read("object_pose")
        if estimate is None:
            return self.fail("object_not_seen", "no object pose estimate yet")
        context = self._require_context()
        position, orientation = resting_pose(
            np.asarray(estimate.position), np.asarray(estimate.orientation)
        )
        if self.params.towards == "centre":
            direction = -position[:2]
            distance = self.params.distance_m
        else:
            goal = self.read("goal_pose")
            if goal is None:
                return self.fail("no_goal", "towards='goal' but no goal_pose on the blackboard")
            direction = np.asarray(goal.position, dtype=float)[:2] - position[:2]
            if float(np.linalg.norm(direction)) <= self.params.stop_within_m:
                self.feedback_message = "already at the goal (xy)"
                return Status.SUCCESS
        inward, contact = _push_face(position, orientation, direction)
        if self.params.towards == "goal":
            distance = min(self.params.distance_m, max(float(np.dot(direction, inward[:2])), 0.0))
        tip_contact = contact - EFFECTIVE_TIP_RADIUS_M * inward
        standoff = tip_contact - STANDOFF_M * inward
        above = standoff.copy()
        above[2] = self.params.approach_height_m
        end = tip_contact + distance * inward
        q = np.asarray(context.robot_observation.position, dtype=float)
        tips = context.tip_positions()
        finger = pick_finger(context.kinematics, q, tips, (above, standoff, tip_contact, end))
        if finger is None:
            return self.fail(
                "no_reachable_push", f"no finger reaches behind the cuboid at {position.round(3)}"
            )
        backed = end - STANDOFF_M * inward
        raised = backed.copy()
        raised[2] = self.params.approach_height_m
        lifted = tips[finger].copy()
        lifted[2] = max(lifted[2], self.params.approach_height_m)
        waypoints = []
        for point in (lifted, above, standoff, tip_contact, end, backed, raised):
            rows = np.array(tips)
            rows[finger] = point
            waypoints.append(rows)
        speed = self.params.speed_mps
        self._trajectory = FingertipTrajectory(
            tips, waypoints, now, limits=MotionLimits(speed, 8.0 * speed, 120.0 * speed)
        )
        self.command(self._trajectory)
        self._start_xy, self._planned_m = position[:2].copy(), distance
        self.feedback_message = f"pushing with finger {finger}"
        return Status.RUNNING

    def _finished(self) -> Status:
        if self.params.towards == "goal":
            self.feedback_message = "pushed towards the goal"
            return Status.SUCCESS
        estimate = self.read("object_pose")
        if estimate is None:
            return self.fail("object_not_seen", "no object pose estimate after the push")
        assert self._start_xy is not None
        moved = inward_progress(self._start_xy, estimate.position)
        if moved < MIN_PROGRESS_FRACTION * self._planned_m:
            return self.fail(
                "object_not_moved",
                f"moved {moved * 1000:.0f} mm inwards (asked {self._planned_m * 1000:.0f})",
            )
        self.feedback_message = f"pushed {moved * 1000:.0f} mm inwards"
        return Status.SUCCESS


def _push_face(
    position: np.ndarray, orientation: np.ndarray, direction_xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Inward normal and contact point (world frame) of the side face to push along
    ``direction_xy`` (world xy, any length): the face whose inward normal is nearest to it."""
    rotation = cuboid.rotation_matrix(orientation)
    vertical_axis, _ = cuboid.vertical_short_axis(orientation)
    along = np.asarray(direction_xy, dtype=float)
    along = along / max(float(np.linalg.norm(along)), 1e-9)
    best = None
    for axis in {0, 1, 2} - {vertical_axis}:
        for sign in (1.0, -1.0):
            outward = sign * rotation[:, axis]
            score = float(np.dot(-outward[:2], along))  # inward normal vs the push
            if best is None or score > best[0]:
                best = (score, outward, cuboid.HALF_SIZE_M[axis])
    _, outward, half = best
    contact = position + half * outward
    contact[2] = position[2] + CONTACT_HEIGHT_M
    return -outward, contact
